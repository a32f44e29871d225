//! How lierl writes numbers for people: durations ("3.5 min") and counts ("12,800"), the same in
//! every message, table and progress line.

/// "12,800" for 12800: env steps and counts as the messages and tables write them.
pub fn thousands(n: u64) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

/// Human-readable duration: "42 s", "3.5 min", "2.1 h", "4.0 days".
pub fn human(seconds: f64) -> String {
    match seconds + 0.0 {
        // (+ 0.0: an empty sum is −0.0, which would print as "-0 s")
        0.0 => "0 s".into(),
        // Under a second to a tenth (a short job's 0.4 s is not "0 s").
        s if s < 0.05 => "under 0.1 s".into(),
        s if s < 0.95 => format!("{s:.1} s"),
        s if s < 120.0 => format!("{s:.0} s"),
        s if s < 7200.0 => format!("{:.1} min", s / 60.0),
        s if s < 172_800.0 => format!("{:.1} h", s / 3600.0),
        s => format!("{:.1} days", s / 86_400.0),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn durations_read_as_people_write_them() {
        assert_eq!(super::human(-0.0), "0 s", "an empty sum is -0.0");
        assert_eq!(super::human(42.4), "42 s");
        assert_eq!((super::human(0.04), super::human(0.4), super::human(0.96), super::human(4.0)), ("under 0.1 s".into(), "0.4 s".into(), "1 s".into(), "4 s".into()));
        assert_eq!(super::human(210.0), "3.5 min");
        assert_eq!(super::human(7560.0), "2.1 h");
        assert_eq!(super::human(345_600.0), "4.0 days");
        assert_eq!(super::thousands(1_234_567), "1,234,567");
        assert_eq!(super::thousands(999), "999");
    }
}
