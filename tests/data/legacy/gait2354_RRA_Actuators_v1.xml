<?xml version="1.0" encoding="UTF-8"?>
<!-- gait2354's RRA residuals and reserves in the layout of OpenSim 1.x actuator files: an
     <ActuatorSet> without an OpenSimDocument version, residuals as <Force> (the force of
     body_A on body_B along direction_A, in body_A = ground) and <Torque>, reserves as
     <GeneralizedForce>. The values are those of gait2354_RRA_Actuators.xml. -->
<ActuatorSet name="gait2354_RRA">
	<defaults>
		<GeneralizedForce name="default">
			<min_control> -infinity </min_control>
			<max_control> infinity </max_control>
			<coordinate> Unassigned </coordinate>
			<optimal_force> 1.0 </optimal_force>
		</GeneralizedForce>
	</defaults>
	<objects>
		<Force name="FX">
			<min_control> -infinity </min_control>
			<max_control> infinity </max_control>
			<body_A> ground </body_A>
			<point_A> 0 0 0 </point_A>
			<direction_A> -1 0 0 </direction_A>
			<body_B> pelvis </body_B>
			<point_B> -0.0724376 0 0 </point_B>
			<optimal_force> 4 </optimal_force>
		</Force>
		<Force name="FY">
			<min_control> -infinity </min_control>
			<max_control> infinity </max_control>
			<body_A> ground </body_A>
			<point_A> 0 0 0 </point_A>
			<direction_A> 0 -1 0 </direction_A>
			<body_B> pelvis </body_B>
			<point_B> -0.0724376 0 0 </point_B>
			<optimal_force> 8 </optimal_force>
		</Force>
		<Force name="FZ">
			<min_control> -infinity </min_control>
			<max_control> infinity </max_control>
			<body_A> ground </body_A>
			<point_A> 0 0 0 </point_A>
			<direction_A> 0 0 -1 </direction_A>
			<body_B> pelvis </body_B>
			<point_B> -0.0724376 0 0 </point_B>
			<optimal_force> 4 </optimal_force>
		</Force>
		<Torque name="MX">
			<min_control> -infinity </min_control>
			<max_control> infinity </max_control>
			<body_A> ground </body_A>
			<direction_A> -1 0 0 </direction_A>
			<body_B> pelvis </body_B>
			<optimal_force> 2 </optimal_force>
		</Torque>
		<Torque name="MY">
			<min_control> -infinity </min_control>
			<max_control> infinity </max_control>
			<body_A> ground </body_A>
			<direction_A> 0 -1 0 </direction_A>
			<body_B> pelvis </body_B>
			<optimal_force> 2 </optimal_force>
		</Torque>
		<Torque name="MZ">
			<min_control> -infinity </min_control>
			<max_control> infinity </max_control>
			<body_A> ground </body_A>
			<direction_A> 0 0 -1 </direction_A>
			<body_B> pelvis </body_B>
			<optimal_force> 2 </optimal_force>
		</Torque>
		<GeneralizedForce name="hip_flexion_r">
			<coordinate> hip_flexion_r </coordinate>
			<optimal_force> 300 </optimal_force>
		</GeneralizedForce>
		<GeneralizedForce name="hip_adduction_r">
			<coordinate> hip_adduction_r </coordinate>
			<optimal_force> 200 </optimal_force>
		</GeneralizedForce>
		<GeneralizedForce name="hip_rotation_r">
			<coordinate> hip_rotation_r </coordinate>
			<optimal_force> 100 </optimal_force>
		</GeneralizedForce>
		<GeneralizedForce name="knee_angle_r">
			<coordinate> knee_angle_r </coordinate>
			<optimal_force> 300 </optimal_force>
		</GeneralizedForce>
		<GeneralizedForce name="ankle_angle_r">
			<coordinate> ankle_angle_r </coordinate>
			<optimal_force> 300 </optimal_force>
		</GeneralizedForce>
		<GeneralizedForce name="subtalar_angle_r">
			<coordinate> subtalar_angle_r </coordinate>
			<optimal_force> 100 </optimal_force>
		</GeneralizedForce>
		<GeneralizedForce name="mtp_angle_r">
			<coordinate> mtp_angle_r </coordinate>
			<optimal_force> 100 </optimal_force>
		</GeneralizedForce>
		<GeneralizedForce name="hip_flexion_l">
			<coordinate> hip_flexion_l </coordinate>
			<optimal_force> 300 </optimal_force>
		</GeneralizedForce>
		<GeneralizedForce name="hip_adduction_l">
			<coordinate> hip_adduction_l </coordinate>
			<optimal_force> 200 </optimal_force>
		</GeneralizedForce>
		<GeneralizedForce name="hip_rotation_l">
			<coordinate> hip_rotation_l </coordinate>
			<optimal_force> 100 </optimal_force>
		</GeneralizedForce>
		<GeneralizedForce name="knee_angle_l">
			<coordinate> knee_angle_l </coordinate>
			<optimal_force> 300 </optimal_force>
		</GeneralizedForce>
		<GeneralizedForce name="ankle_angle_l">
			<coordinate> ankle_angle_l </coordinate>
			<optimal_force> 300 </optimal_force>
		</GeneralizedForce>
		<GeneralizedForce name="subtalar_angle_l">
			<coordinate> subtalar_angle_l </coordinate>
			<optimal_force> 100 </optimal_force>
		</GeneralizedForce>
		<GeneralizedForce name="mtp_angle_l">
			<coordinate> mtp_angle_l </coordinate>
			<optimal_force> 100 </optimal_force>
		</GeneralizedForce>
		<GeneralizedForce name="lumbar_extension">
			<coordinate> lumbar_extension </coordinate>
			<optimal_force> 200 </optimal_force>
		</GeneralizedForce>
		<GeneralizedForce name="lumbar_bending">
			<coordinate> lumbar_bending </coordinate>
			<optimal_force> 200 </optimal_force>
		</GeneralizedForce>
		<GeneralizedForce name="lumbar_rotation">
			<coordinate> lumbar_rotation </coordinate>
			<optimal_force> 200 </optimal_force>
		</GeneralizedForce>
	</objects>
</ActuatorSet>
