<?xml version="1.0" encoding="UTF-8"?>
<!-- An IK setup in the layout of OpenSim 2.2 (version 20201): the trial's files and time
     range sit in an <IKTrialSet>; the optimizer is named. -->
<OpenSimDocument Version="20201">
	<IKTool name="subject01">
		<model_file> subject01_simbody.osim </model_file>
		<IKTaskSet name="gait2354_IK">
			<objects>
				<IKMarkerTask name="Sternum">
					<apply> true </apply>
					<weight> 1 </weight>
				</IKMarkerTask>
				<IKMarkerTask name="R.ASIS">
					<apply> true </apply>
					<weight> 10 </weight>
				</IKMarkerTask>
				<IKMarkerTask name="L.ASIS">
					<apply> true </apply>
					<weight> 10 </weight>
				</IKMarkerTask>
				<IKMarkerTask name="V.Sacral">
					<apply> true </apply>
					<weight> 10 </weight>
				</IKMarkerTask>
				<IKMarkerTask name="R.Heel">
					<apply> false </apply>
					<weight> 5 </weight>
				</IKMarkerTask>
				<IKCoordinateTask name="subtalar_angle_r">
					<apply> true </apply>
					<weight> 100 </weight>
					<value_type> manual_value </value_type>
					<value> 0 </value>
				</IKCoordinateTask>
			</objects>
		</IKTaskSet>
		<optimizer_algorithm> ipopt </optimizer_algorithm>
		<IKTrialSet name="">
			<objects>
				<IKTrial name="first_trial">
					<marker_file> subject01_walk1.trc </marker_file>
					<coordinate_file> Unassigned </coordinate_file>
					<time_range> 0.4 1.6 </time_range>
					<output_motion_file> subject01_walk1_ik.mot </output_motion_file>
					<include_markers> false </include_markers>
				</IKTrial>
			</objects>
		</IKTrialSet>
	</IKTool>
</OpenSimDocument>
