//! UTC civil dates for what the station lists and reports (registry creation times, the bench's
//! run date), without a time-zone database: the proleptic Gregorian calendar.

/// `(year, month, day)` of the UTC day `unix_s` falls in.
pub fn civil_date(unix_s: u64) -> (i64, u32, u32) {
    // Days since 1970-01-01 to a civil date (H. Hinnant's algorithm, eras of 400 years).
    let z = (unix_s / 86_400) as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    // d is in 1..=31 and m in 1..=12 by the algorithm's construction.
    (y, m as u32, d as u32)
}

/// `unix_s` as `YYYY-MM-DD` in UTC.
pub fn date(unix_s: u64) -> String {
    let (y, m, d) = civil_date(unix_s);
    format!("{y:04}-{m:02}-{d:02}")
}

/// `unix_s` as `YYYY-MM-DD HH:MM` in UTC.
pub fn minutes(unix_s: u64) -> String {
    let secs = unix_s % 86_400;
    format!(
        "{} {:02}:{:02}",
        date(unix_s),
        secs / 3600,
        (secs % 3600) / 60
    )
}

/// Seconds since the Unix epoch now (0 if the clock reads before it).
pub fn now_unix_s() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unix_times_read_as_utc_dates_and_minutes() {
        assert_eq!(minutes(0), "1970-01-01 00:00");
        // 2000-02-29 (a leap day of a century year) 12:34 UTC.
        assert_eq!(minutes(951_827_640), "2000-02-29 12:34");
        // 2026-12-20 16:05 UTC.
        assert_eq!(minutes(1_797_782_700), "2026-12-20 16:05");
        assert_eq!(date(1_797_782_700), "2026-12-20");
        assert_eq!(civil_date(1_797_782_700), (2026, 12, 20));
    }
}
