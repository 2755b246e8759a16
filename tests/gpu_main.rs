//! The GPU test binary (libtest-mimic, so that without an adapter the GPU tests show as
//! ignored in the summary, and fail under CI): see tests/gpu.rs.

mod common;
mod gpu;
mod gpu_basins;
mod gpu_faults;

/// Register each listed function of `gpu` as a trial of the given kind.
macro_rules! trials {
    ($t:ident, $kind:ident: $($f:ident),* $(,)?) => {
        $( $t.$kind(stringify!($f), gpu::$f); )*
    };
}

fn main() {
    let mut t = common::Trials::new();
    trials!(t, plain:
        every_shader_variant_validates_with_the_right_entry_point,
        host_structs_match_the_wgsl_layout,
        the_naive_benchmark_kernel_validates,
    );
    trials!(t, gpu:
        kinematic_compliant_lump_matches_the_reference,
        one_mass_force_drive_matches_the_reference,
        one_mass_bilinear_suspension_matches_the_reference,
        two_mass_matches_the_reference,
        electromagnet_ac_and_half_wave_match_the_reference,
        armature_strike_stops_the_instance_and_flags_it,
        lift_off_onset_matches_the_reference,
        rigid_lump_stick_slide_hop_matches_the_reference,
        rigid_lump_with_restitution_matches_the_reference,
        dropped_lump_chatter_settles,
        one_mass_with_rigid_lump_and_impulse_matches_the_reference,
        two_mass_with_compliant_lump_matches_the_reference,
        bulk_layers_with_drag_match_the_reference,
        bulk_of_many_layers_keeps_its_layers_apart,
        bulk_on_a_vertical_machine_never_slides,
        lift_off_and_stick_slip_on_their_boundaries_finish,
        grazing_rigid_touchdown_rests_or_flies_on,
        runs_are_deterministic_and_chunking_does_not_change_rows,
        flights_skip_grid_points_without_changing_rows,
        landing_transients_skip_in_closed_form_without_changing_rows,
        a_pressed_lump_skips_grid_points_without_changing_rows,
        closed_form_trials_skip_their_stages_without_changing_rows,
        gpu_backend_runs_from_the_command_line,
        check_passes_on_a_sample_of_every_bundled_sweep,
        impacts_per_period_are_whole_on_both_backends,
        a_chattering_lump_counts_its_impacts_alike_on_both_backends,
        gpu_energy_residual_is_below_its_floor_on_every_bundled_sweep,
        gpu_rebounds_to_e_squared_the_drop_height,
        gpu_loaded_resonance_is_50_over_sqrt_1_25,
        gpu_soft_contact_reverses_the_transport_like_the_reference,
        gpu_frictionless_incline_accelerates_at_g_sin_theta,
        gpu_landing_transient_is_unsettled_until_it_dies,
        gpu_ensemble_flags_chaotic_hopping_and_not_a_period_1_hop,
        gpu_poincare_samples_show_period_1_then_period_2,
        gpu_bifurcation_sweep_doubles_its_period_at_gamma_3_72,
        gpu_lyapunov_matches_the_linear_rate_and_the_signs_of_the_reference,
        gpu_linear_ramp_follows_the_forced_response_both_ways,
        gpu_ramp_of_the_loaded_machine_matches_the_reference,
        gpu_ramps_carry_the_ac_phase_and_a_kinematic_lump_like_the_reference,
        gpu_check_of_a_ramp_sweep_passes,
    );
    t.gpu(
        "gpu_out_of_memory_retries_the_chunk_smaller_with_the_same_rows",
        gpu_faults::gpu_out_of_memory_retries_the_chunk_smaller_with_the_same_rows,
    );
    t.gpu(
        "a_lost_gpu_falls_back_to_the_reference_from_the_command_line",
        gpu_faults::a_lost_gpu_falls_back_to_the_reference_from_the_command_line,
    );
    t.gpu(
        "gpu_basins_find_the_chatter_and_the_one_flight_orbit_as_the_reference_does",
        gpu_basins::gpu_basins_find_the_chatter_and_the_one_flight_orbit_as_the_reference_does,
    );
    t.run()
}
