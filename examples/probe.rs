use std::path::Path;
fn main() {
    let path = std::env::args().nth(1).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let s = vibrosweep::sweep::Sweep::from_toml(&text, Path::new(&path)).unwrap();
    for i in 0..s.instance_count() {
        let (inst, timing) = s.instance(i).unwrap();
        let t0 = std::time::Instant::now();
        let m = vibrosweep::cpu::simulate(&inst, &timing);
        println!("{i} {:?} {:.3}ms {:?}", s.column_values(i), t0.elapsed().as_secs_f64()*1e3, m);
    }
}
