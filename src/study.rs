//! A study: what the command line's `run` does, as a library call: resolve the output path,
//! choose the backend (`--backend auto`), write the metadata, stream the sweep through the
//! backend into the CSV, and report what happened. The only module that knows both backends.

/// Integrate one instance (the f64 reference) and write its trace as CSV to `out`.
/// `every`: keep every n-th step (contact changes and events are always kept). `label` names
/// `out` in errors.
pub fn write_trace<W: std::io::Write>(
    inst: &crate::model::Instance,
    timing: &crate::sweep::Timing,
    out: W,
    every: u64,
    label: &str,
) -> crate::Result<crate::metrics::Metrics> {
    let mut sink = crate::output::trace::TraceCsv::new(out, label);
    let m = crate::trace(inst, timing, every, &mut sink);
    sink.finish()?;
    Ok(m)
}

/// What `--backend auto` takes for a sweep, and why (one line for the user).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum AutoChoice {
    /// The GPU backend on the adapter of this name.
    Gpu {
        /// Adapter name.
        adapter: String,
        /// Why, in words.
        why: String,
    },
    /// The CPU reference.
    Cpu {
        /// Why, in words.
        why: String,
    },
}

/// `--backend auto`: a hardware GPU always; a software adapter (lavapipe, device type Cpu)
/// only where it is expected to beat the f64 reference on this sweep, which on 2-core
/// lavapipe (measured) is a kinematic tray with a lump (about 6x the reference) and not one_mass
/// (about 1x), two_mass (about 0.3x) or bulk (about 1x): so only when every instance is a
/// kinematic tray with a lump. `adapters` best first, as [`crate::gpu::list_adapters`] gives them.
pub fn auto_choice(
    adapters: &[crate::gpu::AdapterSummary],
    sweep: &crate::sweep::Summary,
) -> AutoChoice {
    if let Some(a) = adapters.iter().find(|a| !a.is_software) {
        return AutoChoice::Gpu {
            adapter: a.name.clone(),
            why: format!("hardware GPU {} ({}, {})", a.name, a.device_type, a.backend),
        };
    }
    let Some(a) = adapters.first() else {
        return AutoChoice::Cpu {
            why: "no GPU adapter found; the CPU reference".into(),
        };
    };
    let others = sweep.instances - sweep.kinematic_lump;
    if others == 0 && sweep.instances > 0 {
        AutoChoice::Gpu {
            adapter: a.name.clone(),
            why: format!(
                "no hardware GPU; the software adapter {} ({}), since every instance is a \
                 kinematic tray with a lump, where it runs about 6x the CPU reference (measured \
                 on 2 cores)",
                a.name, a.device_type
            ),
        }
    } else {
        AutoChoice::Cpu {
            why: format!(
                "no hardware GPU, and the software adapter {} ({}) is not faster than the CPU \
                 reference here: {others} of {} instances are not a kinematic tray with a lump \
                 (measured on 2 cores: one_mass about 1x, two_mass 0.3x, bulk 1x); the CPU \
                 reference",
                a.name, a.device_type, sweep.instances
            ),
        }
    }
}


#[cfg(test)]
mod tests {
    use super::*;
    use crate::gpu::AdapterSummary;
    use crate::sweep::Summary;

    fn adapter(name: &str, software: bool) -> AdapterSummary {
        AdapterSummary {
            name: name.into(),
            backend: "Vulkan".into(),
            device_type: if software { "Cpu" } else { "DiscreteGpu" }.into(),
            driver: String::new(),
            is_software: software,
            limits: String::new(),
        }
    }

    #[test]
    fn auto_takes_software_only_for_kinematic_lumps() {
        let lumps = Summary {
            instances: 10,
            kinematic_lump: 10,
            ..Default::default()
        };
        let mixed = Summary {
            instances: 10,
            kinematic_lump: 9,
            ..Default::default()
        };
        let soft = [adapter("llvmpipe", true)];
        let both = [adapter("RTX", false), adapter("llvmpipe", true)];
        let gpu = |c: AutoChoice| match c {
            AutoChoice::Gpu { adapter, .. } => Some(adapter),
            AutoChoice::Cpu { .. } => None,
        };
        assert_eq!(gpu(auto_choice(&soft, &lumps)).as_deref(), Some("llvmpipe"));
        assert_eq!(gpu(auto_choice(&soft, &mixed)), None);
        assert_eq!(gpu(auto_choice(&both, &mixed)).as_deref(), Some("RTX"));
        assert_eq!(gpu(auto_choice(&[], &lumps)), None);
        match auto_choice(&soft, &mixed) {
            AutoChoice::Cpu { why } => assert!(why.contains("1 of 10"), "{why}"),
            other => panic!("{other:?}"),
        }
    }
}
