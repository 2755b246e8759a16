//! Text helpers of the sweep's messages (a leaf: it depends on no other part of the sweep).

/// Up to three candidates closest to `given`: by edit distance, or sharing its prefix or last part.
pub(crate) fn closest<'a>(given: &str, candidates: impl Iterator<Item = &'a str>) -> Vec<&'a str> {
    let limit = (given.chars().count() / 3).max(2);
    let mut scored: Vec<(usize, usize, &str)> = candidates
        .enumerate()
        .filter_map(|(i, c)| {
            let mut d = edit_distance(given, c);
            let suffix = c.rsplit('.').next() == Some(given);
            if (given.len() >= 3 && c.starts_with(given)) || suffix {
                d = d.min(1);
            }
            (d <= limit).then_some((d, i, c))
        })
        .collect();
    scored.sort_unstable();
    scored.into_iter().take(3).map(|(_, _, c)| c).collect()
}

/// Levenshtein distance between two strings (characters).
pub(crate) fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut prev = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let cur = row[j + 1];
            row[j + 1] = (prev + usize::from(ca != cb)).min(row[j] + 1).min(cur + 1);
            prev = cur;
        }
    }
    row[b.len()]
}

/// A number with 4 significant digits, compact (`2.5e-5`, `0.001`, `400`).
pub(crate) fn sig(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return x.to_string();
    }
    let s = format!("{x:.3e}");
    let (mantissa, exp) = s.split_once('e').unwrap_or((&s, "0"));
    let mantissa = mantissa.trim_end_matches('0').trim_end_matches('.');
    let exp: i32 = exp.parse().unwrap_or(0);
    if (-3..6).contains(&exp) {
        // Re-read the rounded value and print it plainly.
        let v: f64 = format!("{mantissa}e{exp}").parse().unwrap_or(x);
        v.to_string()
    } else {
        format!("{mantissa}e{exp}")
    }
}
