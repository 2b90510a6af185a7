<?xml version="1.0" encoding="UTF-8"?>
<OpenSimDocument Version="20302">
	<AnalyzeTool name="subject01_walk1">
		<model_file> subject01_simbody.osim </model_file>
		<replace_force_set> false </replace_force_set>
		<force_set_files> gait2354_CMC_Actuators.xml </force_set_files>
		<results_directory> ResultsSO </results_directory>
		<output_precision> 8 </output_precision>
		<initial_time> 0.5 </initial_time>
		<final_time> 0.7 </final_time>
		<solve_for_equilibrium_for_auxiliary_states> false </solve_for_equilibrium_for_auxiliary_states>
		<maximum_number_of_integrator_steps> 20000 </maximum_number_of_integrator_steps>
		<AnalysisSet name="Analyses">
			<objects>
				<StaticOptimization name="StaticOptimization">
					<on> true </on>
					<start_time> 0.5 </start_time>
					<end_time> 0.7 </end_time>
					<step_interval> 1 </step_interval>
					<in_degrees> true </in_degrees>
					<use_model_force_set> true </use_model_force_set>
					<activation_exponent> 2 </activation_exponent>
					<use_muscle_physiology> false </use_muscle_physiology>
					<optimizer_convergence_criterion> 0.0001 </optimizer_convergence_criterion>
					<optimizer_max_iterations> 100 </optimizer_max_iterations>
				</StaticOptimization>
				<MuscleAnalysis name="MuscleAnalysis">
					<on> true </on>
				</MuscleAnalysis>
				<Kinematics name="Kinematics">
					<on> false </on>
				</Kinematics>
			</objects>
			<groups/>
		</AnalysisSet>
		<ControllerSet name="Controllers">
			<objects/>
			<groups/>
		</ControllerSet>
		<external_loads_file> subject01_walk1_grf.xml </external_loads_file>
		<states_file/>
		<coordinates_file> reference/subject01_walk1_ik.mot </coordinates_file>
		<speeds_file/>
		<lowpass_cutoff_frequency_for_coordinates> 6 </lowpass_cutoff_frequency_for_coordinates>
	</AnalyzeTool>
</OpenSimDocument>
