//! Basins (MODEL.md section 8) on the GPU: tests/basins.rs's cases, and each row against the
//! reference's by `check`'s rules for the basin columns.

use crate::common::{batch, bouncing_basins, one_flight_per_cycle_speed, sweep};
use crate::gpu::with_gpu;
use vibrosweep::analysis::basins;
use vibrosweep::backend::Backend;
use vibrosweep::check::{point_mismatches, RowScales, Tolerances};
use vibrosweep::metrics::{speed_tolerance, Regime};
use vibrosweep::CpuBackend;

pub fn gpu_basins_find_the_chatter_and_the_one_flight_orbit_as_the_reference_does() {
    with_gpu(
        "gpu_basins_find_the_chatter_and_the_one_flight_orbit_as_the_reference_does",
        |gpu| {
            let s = sweep(&bouncing_basins("[0.5, 1.25]"));
            let b = batch(&s);
            let g = vibrosweep::analysis::run_batch(gpu, &b, 0, &s.run).unwrap();
            let mut cpu = CpuBackend::new(None).unwrap();
            let c = vibrosweep::analysis::run_batch(&mut cpu, &b, 0, &s.run).unwrap();
            // Stuck: one attractor of every state.
            assert_eq!(
                (g[0].attractors, g[0].basin_share),
                (1.0, 1.0),
                "{:?}",
                g[0]
            );
            assert_eq!(g[0].attractor_list[0].regime, Some(Regime::Stick));
            // Bouncing: the chatter-and-lock and the one-flight orbit.
            let list = &g[1].attractor_list;
            assert_eq!((g[1].attractors, list.len()), (2.0, 2), "{list:?}");
            let shares: f64 = list.iter().map(|a| a.share).sum();
            assert!((shares - 1.0).abs() < 1e-12, "{list:?}");
            let fast = list
                .iter()
                .max_by(|a, b| a.transport_speed.total_cmp(&b.transport_speed))
                .unwrap();
            let slow = list
                .iter()
                .min_by(|a, b| a.transport_speed.total_cmp(&b.transport_speed))
                .unwrap();
            let v = one_flight_per_cycle_speed(0.5, 50.0, 30.0);
            // f32 over 60 cycles of 400 steps: 1e-4 relative.
            assert!(
                (fast.transport_speed - v).abs() < 1e-4 * v,
                "{} vs {v}",
                fast.transport_speed
            );
            let ratio = fast.transport_speed / slow.transport_speed;
            assert!((1.7..2.2).contains(&ratio), "speed ratio {ratio}");
            // Member by member: which of the 32 states land elsewhere than on the reference.
            let inst = b[1].0;
            let a_ref = basins::known_amplitude(&inst);
            let (m, _) = basins::members(&b[1..2], &[a_ref], 1, &s.run.basins);
            let (gm, cm) = (gpu.run_batch(&m).unwrap(), cpu.run_batch(&m).unwrap());
            let moved = gm
                .iter()
                .zip(&cm)
                .filter(|(x, y)| {
                    (x.transport_speed - y.transport_speed).abs()
                        > speed_tolerance(y.transport_speed)
                })
                .count();
            eprintln!(
                "basins at throw 1.25: GPU shares {:?}, reference {:?}; {moved} of 32 members \
                 land on another attractor",
                list.iter().map(|a| a.share).collect::<Vec<_>>(),
                c[1].attractor_list
                    .iter()
                    .map(|a| a.share)
                    .collect::<Vec<_>>()
            );
            // check's rules on the basin columns (and every other one).
            for (k, (x, y)) in g.iter().zip(&c).enumerate() {
                let sc = RowScales::of(&b[k].0, &b[k].1);
                let bad = point_mismatches(x, y, &Tolerances::default(), &sc);
                let basin: Vec<_> = bad
                    .iter()
                    .filter(|m| m.metric.starts_with("basin") || m.metric == "attractors")
                    .collect();
                assert!(basin.is_empty(), "row {k}: {basin:?}");
            }
        },
    );
}
