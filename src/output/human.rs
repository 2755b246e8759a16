//! Numbers for people: durations, byte sizes and large counts in human units, with the exact
//! number beside them where it helps (`3.2 h (11,520 s)`, `4.1 GB (4,096,000,000 bytes)`).

/// A whole number with thousands separators: `11520` -> `11,520`.
pub fn grouped(n: u64) -> String {
    let s = n.to_string();
    let mut out = String::with_capacity(s.len() + s.len() / 3);
    for (i, ch) in s.chars().enumerate() {
        if i > 0 && (s.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(ch);
    }
    out
}

/// A number with 2 to 3 significant digits, plain: `3.2`, `12`, `0.41`, `140`.
fn short(v: f64) -> String {
    if v >= 100.0 {
        format!("{v:.0}")
    } else if v >= 10.0 {
        format!("{v:.1}").trim_end_matches(".0").to_string()
    } else {
        let s = format!("{v:.2}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        s.to_string()
    }
}

/// A duration: `0.4 s`, `42 s`, `3.2 min (190 s)`, `3.2 h (11,520 s)`, `2.1 d (181,440 s)`.
pub fn duration(seconds: f64) -> String {
    if !seconds.is_finite() {
        return format!("{seconds} s");
    }
    let exact = || grouped(seconds.round() as u64);
    if seconds < 0.01 {
        "under 0.01 s".to_string()
    } else if seconds < 60.0 {
        format!("{} s", short(seconds))
    } else if seconds < 3600.0 {
        format!("{} min ({} s)", short(seconds / 60.0), exact())
    } else if seconds < 86400.0 {
        format!("{} h ({} s)", short(seconds / 3600.0), exact())
    } else {
        format!("{} d ({} s)", short(seconds / 86400.0), exact())
    }
}

/// A size in SI units: `712 B`, `4.1 kB (4,100 bytes)`, `4.1 GB (4,096,000,000 bytes)`.
pub fn bytes(b: f64) -> String {
    let b = b.max(0.0);
    let units = ["kB", "MB", "GB", "TB", "PB"];
    if b < 1000.0 {
        return format!("{} B", b.round());
    }
    let mut v = b / 1000.0;
    let mut u = 0;
    while v >= 1000.0 && u + 1 < units.len() {
        v /= 1000.0;
        u += 1;
    }
    format!(
        "{} {} ({} bytes)",
        short(v),
        units[u],
        grouped(b.round() as u64)
    )
}

/// A count: exact below a million (`25,000`), else in words with the exact number
/// (`204.8 million (204,800,000)`, `3.1 billion (3,100,000,000)`).
pub fn count(n: f64) -> String {
    if !(n.is_finite() && n >= 0.0) {
        return format!("{n}");
    }
    let exact = grouped(n.round() as u64);
    if n < 1e6 {
        return exact;
    }
    let (v, word) = if n < 1e9 {
        (n / 1e6, "million")
    } else if n < 1e12 {
        (n / 1e9, "billion")
    } else {
        (n / 1e12, "trillion")
    };
    let v = format!("{v:.1}");
    format!("{} {word} ({exact})", v.trim_end_matches(".0"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn human_units() {
        assert_eq!(grouped(0), "0");
        assert_eq!(grouped(999), "999");
        assert_eq!(grouped(11520), "11,520");
        assert_eq!(grouped(4_096_000_000), "4,096,000,000");
        assert_eq!(duration(0.4), "0.4 s");
        assert_eq!(duration(0.002), "under 0.01 s");
        assert_eq!(duration(42.0), "42 s");
        assert_eq!(duration(190.0), "3.17 min (190 s)");
        assert_eq!(duration(11520.0), "3.2 h (11,520 s)");
        assert_eq!(duration(181_440.0), "2.1 d (181,440 s)");
        assert_eq!(bytes(712.0), "712 B");
        assert_eq!(bytes(4_096_000_000.0), "4.1 GB (4,096,000,000 bytes)");
        assert_eq!(bytes(3_797_000.0), "3.8 MB (3,797,000 bytes)");
        assert_eq!(count(25_000.0), "25,000");
        assert_eq!(count(204_800_000.0), "204.8 million (204,800,000)");
        assert_eq!(count(3e9), "3 billion (3,000,000,000)");
    }
}
