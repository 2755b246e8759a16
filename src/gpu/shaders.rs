//! The one table of embedded shaders, and the generated header that specialises the
//! integrator per sweep: the option set ([`Variant`]) and the index tables of
//! [`crate::gpu::layout`] become WGSL `const`s, so a sweep pays only for the options it uses
//! and private arrays are sized by the largest layer count in the batch.

use super::layout::{self, quad, slot};

/// Threads per workgroup of the integrator (the shader's `@workgroup_size`).
pub const WORKGROUP_SIZE: u32 = 64;

/// Loop iterations llvmpipe may count against its limit per iteration of the integrator's
/// main loop (an upper estimate; the shader flags `CUT` if the limiter ever ends a submission).
pub const WORK_ITER: u32 = 16;

/// A file of shaders/, embedded.
#[derive(Clone, Copy, Debug)]
pub struct ShaderFile {
    /// File name under shaders/.
    pub name: &'static str,
    /// Its text.
    pub text: &'static str,
}

macro_rules! shader_file {
    ($name:literal) => {
        ShaderFile {
            name: $name,
            text: include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/shaders/", $name)),
        }
    };
}

/// An embedded shader: its name (for messages), entry point and the files its source joins.
#[derive(Clone, Copy, Debug)]
pub struct Shader {
    /// Name in messages.
    pub name: &'static str,
    /// Compute entry point.
    pub entry: &'static str,
    /// The files of shaders/ joined, in this order, after the generated header into one module
    /// (each as written; WGSL declarations may come in any order).
    pub files: &'static [ShaderFile],
}

/// Every shader of the crate.
pub const SHADERS: &[Shader] = &[Shader {
    name: "sweep",
    entry: "integrate",
    files: &[
        shader_file!("layout.wgsl"),
        shader_file!("numerics.wgsl"),
        shader_file!("machine.wgsl"),
        shader_file!("contact.wgsl"),
        shader_file!("flight.wgsl"),
        shader_file!("events.wgsl"),
        shader_file!("metrics.wgsl"),
        shader_file!("main.wgsl"),
    ],
}];

/// Test-only: joined after the integrator's files into a variant with [`Variant::cut_hook`].
pub const CUT_HOOK: ShaderFile = shader_file!("cut_hook.wgsl");

/// The integrator shader.
pub fn integrator() -> &'static Shader {
    &SHADERS[0]
}

/// Where the generated header's lines are, in [`Joined::locate`].
pub const HEADER_PART: &str = "<generated header>";

/// A shader's source as one module: the text naga and the driver get, and where each part
/// (the generated header, then each file) begins in it, so that a line of the text can be
/// mapped back to its file.
#[derive(Clone, Debug)]
pub struct Joined {
    /// The whole WGSL module.
    pub text: String,
    /// (part, its first line in `text`, 1-based), in order: [`HEADER_PART`] or `shaders/<file>`.
    pub parts: Vec<(String, usize)>,
}

impl Joined {
    /// Join parts (name, text) in order; each text ends with a newline (one is added if not).
    pub fn new<'a>(parts: impl IntoIterator<Item = (String, &'a str)>) -> Joined {
        let mut text = String::new();
        let mut list = Vec::new();
        let mut line = 1;
        for (name, t) in parts {
            list.push((name, line));
            text.push_str(t);
            if !t.ends_with('\n') {
                text.push('\n');
            }
            line += t.lines().count();
        }
        Joined { text, parts: list }
    }

    /// The part and the line in it (1-based) of line `line` (1-based) of the joined text.
    pub fn locate(&self, line: usize) -> Option<(&str, usize)> {
        if line == 0 || line > self.text.lines().count() {
            return None;
        }
        let k = self.parts.partition_point(|(_, first)| *first <= line);
        let (name, first) = &self.parts[k.checked_sub(1)?];
        Some((name, line - first + 1))
    }

    /// `msg` with every `path:LINE:COL` (a position in the joined text, as naga's and wgpu's
    /// messages give it) written as `part:line:COL`.
    pub fn annotate(&self, msg: &str, path: &str) -> String {
        let pat = format!("{path}:");
        let mut out = String::with_capacity(msg.len());
        let mut rest = msg;
        while let Some(at) = rest.find(&pat) {
            out.push_str(&rest[..at]);
            let after = &rest[at + pat.len()..];
            let digits = after.bytes().take_while(u8::is_ascii_digit).count();
            let col = after[digits..]
                .strip_prefix(':')
                .map_or(0, |c| c.bytes().take_while(u8::is_ascii_digit).count());
            match after[..digits]
                .parse::<usize>()
                .ok()
                .and_then(|l| self.locate(l))
            {
                Some((part, l)) if col > 0 => {
                    out.push_str(&format!(
                        "{part}:{l}:{}",
                        &after[digits + 1..digits + 1 + col]
                    ));
                    rest = &after[digits + 1 + col..];
                }
                _ => {
                    out.push_str(&pat);
                    rest = after;
                }
            }
        }
        out.push_str(rest);
        out
    }

    /// Parse and validate with naga (every capability): the module, or the error with its
    /// position mapped to a file (`label` names the shader in the message).
    pub fn module(&self, label: &str) -> std::result::Result<naga::Module, String> {
        const PATH: &str = "joined";
        let err = |emitted: String, loc: Option<naga::SourceLocation>| {
            let at = loc
                .and_then(|l| {
                    self.locate(l.line_number as usize)
                        .map(|(p, n)| format!("{p}:{n}:{}", l.line_position))
                })
                .unwrap_or_else(|| "(no position)".to_string());
            format!(
                "{label} at {at}:\n{}\n(the margin's line numbers are those of the joined source)",
                self.annotate(&emitted, PATH)
            )
        };
        let module = naga::front::wgsl::parse_str(&self.text).map_err(|e| {
            err(
                e.emit_to_string_with_path(&self.text, PATH),
                e.location(&self.text),
            )
        })?;
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::all(),
        )
        .validate(&module)
        .map_err(|e| {
            err(
                e.emit_to_string_with_path(&self.text, PATH),
                e.location(&self.text),
            )
        })?;
        Ok(module)
    }
}

/// Machine kind code (`MACHINE` in the shader).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum MachineCode {
    /// Prescribed tray.
    Kinematic = 0,
    /// One active mass.
    OneMass = 1,
    /// Active and reactive mass.
    TwoMass = 2,
}

/// Drive code (`DRIVE`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DriveCode {
    /// Kinematic tray (no force).
    Kinematic = 0,
    /// F0 sin(omega t).
    Force = 1,
    /// Electromagnet, ac supply.
    EmAc = 2,
    /// Electromagnet, half-wave supply.
    EmHalfWave = 3,
}

/// Contact code (`CONTACT`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ContactCode {
    /// No material.
    None = 0,
    /// Kelvin-Voigt.
    Compliant = 1,
    /// Newton restitution.
    Rigid = 2,
}

/// The option set a pipeline is specialised for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Variant {
    /// Machine.
    pub machine: MachineCode,
    /// Drive.
    pub drive: DriveCode,
    /// Contact (None = empty tray).
    pub contact: ContactCode,
    /// Largest layer count in the batch (0 without material).
    pub kmax: u32,
    /// Any instance with air drag.
    pub drag: bool,
    /// Any instance with an impulse.
    pub impulse: bool,
    /// Any instance with a bilinear suspension.
    pub bilinear: bool,
    /// Test-only: the stand-in for a loop limiter (shaders/cut_hook.wgsl), set only while
    /// the backend's cut_after is set (`GpuBackend::set_cut_after`). Without it the shader
    /// has no such code (the header's stubs `cut_start`, `cut_reached` never cut).
    pub cut_hook: bool,
}

/// `const NAME: u32 = V;` in the generated header.
fn def_u32(h: &mut String, name: &str, v: u32) {
    h.push_str(&format!("const {name}: u32 = {v}u;\n"));
}

/// `const NAME: bool = V;` in the generated header.
fn def_bool(h: &mut String, name: &str, v: bool) {
    h.push_str(&format!("const {name}: bool = {v};\n"));
}

/// The storage state's fixed slots, accumulators, flags and status bits, as WGSL constants.
fn layout_constants(h: &mut String) {
    // Fixed slots of the storage state.
    def_u32(h, "SL_M", slot::M as u32);
    def_u32(h, "SL_PHI", slot::PHI as u32);
    def_u32(h, "SL_U", slot::U as u32);
    def_u32(h, "SL_VU", slot::VU as u32);
    def_u32(h, "SL_R", slot::R as u32);
    def_u32(h, "SL_RV", slot::RV as u32);
    def_u32(h, "SL_Q", slot::Q as u32);
    def_u32(h, "NQ", quad::N as u32);
    def_u32(h, "STATE_SLOTS", layout::STATE_SLOTS as u32);
    def_u32(h, "SKIP_FLIGHT", layout::SKIP_FLIGHT);
    def_u32(h, "SKIP_PRESSED", layout::SKIP_PRESSED);
    def_u32(h, "SKIP_STAGES", layout::SKIP_STAGES);
    def_u32(h, "ACC_SLOTS", layout::ACC_SLOTS as u32);
    def_u32(h, "MAXL", layout::MAX_LAYERS as u32);
    for (name, idx) in layout::ACC {
        def_u32(h, &format!("A_{name}"), *idx as u32);
    }
    for (name, bit) in layout::FLAGS {
        def_u32(h, &format!("F_{name}"), *bit);
    }
    for (name, bit) in layout::STATUS {
        def_u32(h, &format!("S_{name}"), *bit);
    }
    h.push_str(&format!("const EMPTY: f32 = {:e};\n", layout::EMPTY));
    h.push_str(&format!(
        "const IMPACT_SPEED: f32 = {:e};\n",
        crate::metrics::IMPACT_SPEED
    ));
}

impl Variant {
    /// Words of the Poincare point.
    pub fn poincare_dim(&self) -> u32 {
        let mut n = 0;
        if self.machine != MachineCode::Kinematic {
            n += 4;
        }
        if matches!(self.drive, DriveCode::EmAc | DriveCode::EmHalfWave) {
            n += 1;
        }
        if self.kmax > 0 {
            n += 1 + 2 * self.kmax;
        }
        n
    }

    /// The WGSL header that precedes the shader body.
    pub fn header(&self) -> String {
        let mut h =
            String::from("// Generated by src/gpu/shaders.rs (Variant::header); do not edit.\n");
        let kmax = self.option_constants(&mut h);
        let ns = self.state_packing(&mut h, kmax);
        let nev = self.array_sizes(&mut h, ns, kmax);
        layout_constants(&mut h);
        self.unrolled_loops(&mut h, ns, nev);
        h
    }

    /// The variant's options as constants; the layer count the arrays are sized for.
    fn option_constants(&self, h: &mut String) -> u32 {
        def_u32(h, "WG_SIZE", WORKGROUP_SIZE);
        def_u32(h, "MACHINE", self.machine as u32);
        def_u32(h, "DRIVE", self.drive as u32);
        def_u32(h, "CONTACT", self.contact as u32);
        let kmax = if self.contact == ContactCode::None {
            0
        } else {
            self.kmax.max(1)
        };
        def_u32(h, "KMAX", kmax);
        def_u32(h, "KARR", kmax.max(1));
        def_bool(h, "DRAG", self.drag && kmax > 0);
        def_bool(
            h,
            "IMPULSE",
            self.impulse && self.machine != MachineCode::Kinematic,
        );
        def_bool(
            h,
            "BILINEAR",
            self.bilinear && self.machine == MachineCode::OneMass,
        );
        def_bool(
            h,
            "EM",
            matches!(self.drive, DriveCode::EmAc | DriveCode::EmHalfWave),
        );
        // Closed-form flight: a lump without drag is ballistic between contacts.
        def_bool(h, "CF", kmax == 1 && !self.drag);
        kmax
    }

    /// Packed private state: machine, flux, material, then the quadratures in use; the
    /// state's length.
    fn state_packing(&self, h: &mut String, kmax: u32) -> u32 {
        let nm = if self.machine == MachineCode::Kinematic {
            0
        } else {
            4
        };
        let nphi = u32::from(matches!(
            self.drive,
            DriveCode::EmAc | DriveCode::EmHalfWave
        ));
        let mut i = 0u32;
        def_u32(h, "I_M", i);
        i += nm;
        def_u32(h, "I_PHI", i);
        i += nphi;
        def_u32(h, "I_U", i);
        def_u32(h, "I_VU", i + 1);
        if kmax > 0 {
            i += 2;
        }
        def_u32(h, "I_R", i);
        i += kmax;
        def_u32(h, "I_RV", i);
        i += kmax;
        let on = [
            true,
            nm > 0,
            kmax > 0,
            kmax > 0 && self.contact == ContactCode::Compliant,
            self.drag && kmax > 0,
            nphi > 0,
            nphi > 0,
            true,
        ];
        let names = [
            "DRIVE",
            "DAMPING",
            "FRICTION",
            "CONTACT",
            "DRAG",
            "ELECTRICAL",
            "COPPER",
            "DRIVE_ABS",
        ];
        for (q, name) in names.iter().enumerate() {
            def_u32(h, &format!("Q_{name}"), if on[q] { i } else { 0 });
            def_bool(h, &format!("HAS_Q_{name}"), on[q]);
            def_u32(h, &format!("QQ_{name}"), q as u32);
            if on[q] {
                i += 1;
            }
        }
        def_u32(h, "NS", i.max(1));
        i
    }

    /// Array sizes, loop bounds and the Poincare point's size; the event slots.
    fn array_sizes(&self, h: &mut String, i: u32, kmax: u32) -> u32 {
        // Private arrays are at least 8 long, so constant indices of unused parts stay in range.
        def_u32(h, "NSARR", i.max(8));
        let nev = 2 * kmax.max(1) + 5;
        def_u32(h, "NEV", nev);
        // Loop iterations llvmpipe may count per iteration of the main loop (upper estimate:
        // the main loop plus every inner loop that Mesa does not unroll; see WORK_LIMIT in
        // dispatch.rs), and the most iterations from any point to the next place a lane can
        // stop (a trial, 16 locating trials, the final one, a few evaluations).
        def_u32(h, "WORK_ITER", WORK_ITER);
        def_u32(h, "STRETCH", 100);
        def_u32(h, "PD", self.poincare_dim());
        def_u32(h, "PDARR", self.poincare_dim().max(1));
        nev
    }

    /// The state-vector loops written out with constant indices: llvmpipe keeps a private
    /// array in registers only when every index is a constant.
    fn unrolled_loops(&self, h: &mut String, i: u32, nev: u32) {
        let ns = i.max(1);
        let unrolled = |name: &str, args: &str, stmt: &dyn Fn(u32) -> String| {
            let body: String = (0..ns).map(|k| format!("    {}\n", stmt(k))).collect();
            format!("fn {name}({args}) {{\n{body}}}\n")
        };
        h.push_str(&unrolled("copy_s0_st", "", &|k| {
            format!("st[{k}] = s0[{k}];")
        }));
        h.push_str(&unrolled("copy_s1_st", "", &|k| {
            format!("st[{k}] = s1[{k}];")
        }));
        h.push_str(&unrolled("copy_dv_k1", "", &|k| {
            format!("k1[{k}] = dv[{k}];")
        }));
        h.push_str(&unrolled("copy_s1_s0", "", &|k| {
            format!("s0[{k}] = s1[{k}];")
        }));
        h.push_str(&unrolled("copy_st_s1", "", &|k| {
            format!("s1[{k}] = st[{k}];")
        }));
        h.push_str(&unrolled("copy_s0_saved", "", &|k| {
            format!("saved[{k}] = s0[{k}];")
        }));
        h.push_str(&unrolled("copy_saved_s0", "", &|k| {
            format!("s0[{k}] = saved[{k}];")
        }));
        // The Kahan compensation, and k1 and g0 of a lane that stopped ready to plan, kept in
        // its storage state in the packed order (only the shader reads them).
        h.push_str(&unrolled("store_comp", "", &|k| {
            format!("states[idx].comp[{k}] = cmp[{k}];")
        }));
        h.push_str(&unrolled("load_comp", "", &|k| {
            format!("cmp[{k}] = states[idx].comp[{k}];")
        }));
        h.push_str(&unrolled("store_k1", "", &|k| {
            format!("states[idx].k1[{k}] = k1[{k}];")
        }));
        h.push_str(&unrolled("load_k1", "", &|k| {
            format!("k1[{k}] = states[idx].k1[{k}];")
        }));
        h.push_str(&format!(
            "fn store_g0() {{\n{}}}\nfn load_g0() {{\n{}}}\n",
            (0..nev)
                .map(|k| format!("    states[idx].g0[{k}] = g0[{k}];\n"))
                .collect::<String>(),
            (0..nev)
                .map(|k| format!("    g0[{k}] = states[idx].g0[{k}];\n"))
                .collect::<String>()
        ));
        h.push_str(&format!(
            "fn copy_gev_g0() {{\n{}}}\n",
            (0..nev)
                .map(|k| format!("    g0[{k}] = gev[{k}];\n"))
                .collect::<String>()
        ));
        h.push_str(&unrolled("rk_stage1", "h: f32", &|k| {
            format!("st[{k}] = s0[{k}] + 0.5 * h * k1[{k}];")
        }));
        h.push_str(&unrolled("rk_stage2", "h: f32", &|k| {
            format!("kacc[{k}] = k1[{k}] + 2.0 * dv[{k}]; st[{k}] = s0[{k}] + 0.5 * h * dv[{k}];")
        }));
        h.push_str(&unrolled("rk_stage3", "h: f32", &|k| {
            format!("kacc[{k}] += 2.0 * dv[{k}]; st[{k}] = s0[{k}] + h * dv[{k}];")
        }));
        h.push_str(&unrolled("rk_final", "h: f32", &|k| {
            format!("inc[{k}] = h / 6.0 * (kacc[{k}] + dv[{k}]); s1[{k}] = s0[{k}] + inc[{k}];")
        }));
        // Kahan: s0 += inc with the rounding of the previous additions carried in cmp.
        h.push_str(&unrolled("accept_comp", "", &|k| {
            format!(
                "{{ let y = inc[{k}] - cmp[{k}]; let t = opaque(s0[{k}] + y); cmp[{k}] = (t - s0[{k}]) - y; s0[{k}] = t; }}"
            )
        }));
        if !self.cut_hook {
            // No stand-in for a loop limiter (shaders/cut_hook.wgsl): loops never cut.
            h.push_str("fn cut_start() {}\nfn cut_reached() -> bool {\n    return false;\n}\n");
        }
        h.push_str(&format!(
            "fn sum_s1() -> f32 {{\n    return {};\n}}\n",
            (0..ns)
                .map(|k| format!("s1[{k}]"))
                .collect::<Vec<_>>()
                .join(" + ")
        ));
    }

    /// The generated header, then the integrator's files (and, with `cut_hook`, the test-only
    /// [`CUT_HOOK`]): the module a pipeline is built from, with where each part begins.
    pub fn joined(&self) -> Joined {
        let files = integrator()
            .files
            .iter()
            .chain(self.cut_hook.then_some(&CUT_HOOK))
            .map(|f| (format!("shaders/{}", f.name), f.text));
        let header = self.header();
        Joined::new(std::iter::once((HEADER_PART.to_string(), header.as_str())).chain(files))
    }

    /// The WGSL a pipeline is built from ([`Self::joined`]'s text).
    pub fn source(&self) -> String {
        self.joined().text
    }

    /// A short name for labels and messages.
    pub fn label(&self) -> String {
        format!(
            "sweep.integrate.m{}d{}c{}k{}{}{}{}{}",
            self.machine as u32,
            self.drive as u32,
            self.contact as u32,
            self.kmax,
            if self.drag { "D" } else { "" },
            if self.impulse { "I" } else { "" },
            if self.bilinear { "B" } else { "" },
            if self.cut_hook { "X" } else { "" }
        )
    }

    /// A set of variants that covers every branch of the shader (for validation tests).
    pub fn coverage() -> Vec<Variant> {
        let mut v = Vec::new();
        for machine in [
            MachineCode::Kinematic,
            MachineCode::OneMass,
            MachineCode::TwoMass,
        ] {
            let drives: &[DriveCode] = if machine == MachineCode::Kinematic {
                &[DriveCode::Kinematic]
            } else {
                &[DriveCode::Force, DriveCode::EmAc, DriveCode::EmHalfWave]
            };
            for &drive in drives {
                for (contact, kmax) in [
                    (ContactCode::None, 0),
                    (ContactCode::Compliant, 1),
                    (ContactCode::Compliant, 16),
                    (ContactCode::Rigid, 1),
                ] {
                    for extra in [false, true] {
                        v.push(Variant {
                            machine,
                            drive,
                            contact,
                            kmax,
                            drag: extra,
                            impulse: extra,
                            bilinear: extra,
                            cut_hook: false,
                        });
                    }
                }
            }
        }
        // The test-only hook, once (it does not depend on the options).
        let last = *v.last().expect("variants");
        v.push(Variant {
            cut_hook: true,
            ..last
        });
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Joined {
        Joined::new([
            (HEADER_PART.to_string(), "const A: u32 = 1u;\n"),
            ("shaders/a.wgsl".to_string(), "// a\nfn fa() {}\n\n"),
            (
                "shaders/b.wgsl".to_string(),
                "// b\nfn fb() -> u32 {\n    return A + B;\n}",
            ),
        ])
    }

    #[test]
    fn a_line_of_the_joined_source_maps_back_to_its_file() {
        let j = sample();
        assert_eq!(j.text.lines().count(), 8);
        assert!(
            j.text.ends_with("}\n"),
            "a newline is added after a part without one"
        );
        let want = [
            (HEADER_PART, 1),
            ("shaders/a.wgsl", 1),
            ("shaders/a.wgsl", 2),
            ("shaders/a.wgsl", 3),
            ("shaders/b.wgsl", 1),
            ("shaders/b.wgsl", 2),
            ("shaders/b.wgsl", 3),
            ("shaders/b.wgsl", 4),
        ];
        for (k, w) in want.iter().enumerate() {
            assert_eq!(j.locate(k + 1), Some(*w), "line {}", k + 1);
        }
        assert_eq!(j.locate(0), None);
        assert_eq!(j.locate(9), None);
        assert_eq!(
            j.annotate("at joined:7:12 and joined:99:1, joined:x", "joined"),
            "at shaders/b.wgsl:3:12 and joined:99:1, joined:x"
        );
    }

    #[test]
    fn a_naga_error_names_the_file_and_line() {
        let e = sample().module("test").unwrap_err();
        assert!(e.starts_with("test at shaders/b.wgsl:3:"), "{e}");
        assert!(e.contains("shaders/b.wgsl:3:"), "{e}");
    }

    #[test]
    fn every_file_of_the_integrator_is_joined_in_order_after_the_header() {
        let v = Variant::coverage()[0];
        let j = v.joined();
        let lines: Vec<&str> = j.text.lines().collect();
        assert_eq!(j.parts[0].0, HEADER_PART);
        assert_eq!(j.parts.len(), integrator().files.len() + 1);
        for (f, (name, first)) in integrator().files.iter().zip(&j.parts[1..]) {
            assert_eq!(*name, format!("shaders/{}", f.name));
            // Each file's text appears whole, from its first line on.
            let n = f.text.lines().count();
            assert_eq!(
                lines[first - 1..first - 1 + n].join("\n"),
                f.text.trim_end_matches('\n')
            );
        }
        let at = lines
            .iter()
            .position(|l| l.starts_with("fn integrate("))
            .unwrap()
            + 1;
        let main = integrator()
            .files
            .iter()
            .find(|f| f.name == "main.wgsl")
            .unwrap();
        let want = main
            .text
            .lines()
            .position(|l| l.starts_with("fn integrate("))
            .unwrap()
            + 1;
        assert_eq!(j.locate(at), Some(("shaders/main.wgsl", want)));
    }

    #[test]
    fn only_a_variant_with_the_cut_hook_reads_cut_after() {
        for v in Variant::coverage() {
            let src = v.source();
            assert_eq!(src.contains("disp.cut_after"), v.cut_hook, "{}", v.label());
            assert_eq!(src.contains("work >= cut_at"), v.cut_hook, "{}", v.label());
            assert!(src.contains("fn cut_reached"), "{}", v.label());
        }
        assert!(Variant::coverage().iter().any(|v| v.cut_hook));
    }
}
