//! Marching squares: the level set of a field sampled on a grid, as line segments in grid
//! coordinates (x = column index, y = row index, fractional where the level crosses an edge
//! by linear interpolation). Cells with a NaN corner are left out.

/// A line segment between two points.
pub type Segment = [(f64, f64); 2];

/// The segments of `field = level` over an `nx` x `ny` grid, `field[j * nx + i]` at (i, j).
/// A corner counts as above the level when its value is greater; a saddle cell (opposite
/// corners above) is resolved by the mean of its four corners.
pub fn contour(field: &[f64], nx: usize, ny: usize, level: f64) -> Vec<Segment> {
    assert_eq!(field.len(), nx * ny, "field of {nx} x {ny} values");
    let mut out = Vec::new();
    if nx < 2 || ny < 2 {
        return out;
    }
    for j in 0..ny - 1 {
        for i in 0..nx - 1 {
            // Corners counter-clockwise from (i, j): v0 (i, j), v1 (i+1, j), v2 (i+1, j+1), v3 (i, j+1).
            let v = [
                field[j * nx + i],
                field[j * nx + i + 1],
                field[(j + 1) * nx + i + 1],
                field[(j + 1) * nx + i],
            ];
            if v.iter().any(|x| x.is_nan()) {
                continue;
            }
            cell_segments(&v, i as f64, j as f64, level, &mut out);
        }
    }
    out
}

/// The segments of one cell with corner values `v` (see [`contour`]) at (i, j).
fn cell_segments(v: &[f64; 4], i: f64, j: f64, level: f64, out: &mut Vec<Segment>) {
    let corner = [(i, j), (i + 1.0, j), (i + 1.0, j + 1.0), (i, j + 1.0)];
    let above: Vec<bool> = v.iter().map(|&x| x > level).collect();
    // Edge k joins corner k and corner k+1 (mod 4): bottom, right, top, left.
    let crossing = |k: usize| -> Option<(f64, f64)> {
        let (a, b) = (k, (k + 1) % 4);
        if above[a] == above[b] {
            return None;
        }
        let t = (level - v[a]) / (v[b] - v[a]);
        let (pa, pb) = (corner[a], corner[b]);
        Some((pa.0 + t * (pb.0 - pa.0), pa.1 + t * (pb.1 - pa.1)))
    };
    let edges: Vec<(usize, (f64, f64))> =
        (0..4).filter_map(|k| crossing(k).map(|p| (k, p))).collect();
    match edges.len() {
        2 => out.push([edges[0].1, edges[1].1]),
        4 => {
            // Saddle: corners 0 and 2 on one side, 1 and 3 on the other. The centre decides
            // which pair is joined through the middle; cut off the other pair's corners.
            let centre_above = (v[0] + v[1] + v[2] + v[3]) / 4.0 > level;
            let p = |k: usize| edges[k].1;
            // Corner c is cut off by the segment joining its two edges: c-1 (mod 4) and c.
            let cut_1_and_3 = centre_above == above[0];
            if cut_1_and_3 {
                out.push([p(0), p(1)]); // corner 1: edges 0 and 1
                out.push([p(2), p(3)]); // corner 3: edges 2 and 3
            } else {
                out.push([p(3), p(0)]); // corner 0: edges 3 and 0
                out.push([p(1), p(2)]); // corner 2: edges 1 and 2
            }
        }
        _ => {}
    }
}
