//! Colour maps: viridis for a quantity of one sign, a blue-white-red diverging map centred on
//! zero for a signed one (reverse transport blue, forward red), fixed colours per category.

use plotters::style::RGBColor;

/// Viridis at 11 evenly spaced stops (matplotlib's table, sampled).
const VIRIDIS: [(u8, u8, u8); 11] = [
    (68, 1, 84),
    (72, 36, 117),
    (65, 68, 135),
    (53, 95, 141),
    (42, 120, 142),
    (33, 145, 140),
    (34, 168, 132),
    (68, 191, 112),
    (122, 209, 81),
    (189, 223, 38),
    (253, 231, 37),
];

/// Blue (negative) through near-white (zero) to red (positive): ColorBrewer's RdBu, reversed.
const DIVERGING: [(u8, u8, u8); 7] = [
    (33, 102, 172),
    (103, 169, 207),
    (209, 229, 240),
    (247, 247, 247),
    (253, 219, 199),
    (239, 138, 98),
    (178, 24, 43),
];

/// A cell without a value (NaN): light grey.
pub const NO_VALUE: RGBColor = RGBColor(215, 215, 215);

fn interpolate(stops: &[(u8, u8, u8)], t: f64) -> RGBColor {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (stops.len() - 1) as f64;
    let k = (x.floor() as usize).min(stops.len() - 2);
    let f = x - k as f64;
    let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * f).round() as u8;
    let (a, b) = (stops[k], stops[k + 1]);
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// How values map to colours on a map and its colour bar.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scale {
    /// The data's range (finite min and max): the colour bar's ends.
    pub min: f64,
    /// See `min`.
    pub max: f64,
    /// Diverging around zero (the data takes both signs).
    pub diverging: bool,
}

impl Scale {
    /// The scale of the finite values among `values`; None when there are none.
    pub fn of(values: impl IntoIterator<Item = f64>) -> Option<Scale> {
        let (mut min, mut max) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in values.into_iter().filter(|v| v.is_finite()) {
            min = min.min(v);
            max = max.max(v);
        }
        (min <= max).then_some(Scale {
            min,
            max,
            diverging: min < 0.0 && max > 0.0,
        })
    }

    /// The colour of a value (NaN: [`NO_VALUE`]). Diverging: zero is the centre and the
    /// larger magnitude reaches the map's end; else min to max over viridis.
    pub fn colour(&self, v: f64) -> RGBColor {
        if !v.is_finite() {
            return NO_VALUE;
        }
        if self.diverging {
            let m = self.min.abs().max(self.max.abs());
            interpolate(&DIVERGING, 0.5 + 0.5 * v / m)
        } else if self.max > self.min {
            interpolate(&VIRIDIS, (v - self.min) / (self.max - self.min))
        } else {
            interpolate(&VIRIDIS, 0.5)
        }
    }
}

/// The colour of a category: fixed for the regimes and directions, else from a palette by
/// its rank; NaN (none) in grey.
pub fn category_colour(name: &str, rank: usize) -> RGBColor {
    match name {
        "stick" => RGBColor(120, 120, 120),
        "slide" => RGBColor(66, 146, 198),
        "hop" => RGBColor(65, 171, 93),
        "aperiodic" => RGBColor(215, 48, 39),
        "unsettled" => RGBColor(253, 174, 97),
        "stopped" => RGBColor(20, 20, 20),
        "forward" => RGBColor(178, 24, 43),
        "reverse" => RGBColor(33, 102, 172),
        "in_place" => RGBColor(190, 190, 190),
        "NaN" | "" => NO_VALUE,
        _ => {
            const PALETTE: [RGBColor; 6] = [
                RGBColor(117, 112, 179),
                RGBColor(231, 41, 138),
                RGBColor(102, 166, 30),
                RGBColor(230, 171, 2),
                RGBColor(166, 118, 29),
                RGBColor(27, 158, 119),
            ];
            PALETTE[rank % PALETTE.len()]
        }
    }
}

/// The order categories are listed in a legend: regimes, then directions, then others
/// alphabetically, none (NaN) last.
pub fn category_order(name: &str) -> (usize, String) {
    const KNOWN: [&str; 9] = [
        "stick",
        "slide",
        "hop",
        "aperiodic",
        "unsettled",
        "stopped",
        "forward",
        "in_place",
        "reverse",
    ];
    match KNOWN.iter().position(|k| *k == name) {
        Some(k) => (k, String::new()),
        None if name == "NaN" || name.is_empty() => (usize::MAX, String::new()),
        None => (KNOWN.len(), name.to_string()),
    }
}
