//! What the sweep figures call the table's columns: axis labels with their units, and each
//! metric's caption, axis label and companion (the bearing error beside the separation error).

/// Known metrics: column, panel caption, title noun, axis label.
const METRICS: [(&str, &str, &str, &str); 13] = [
    (
        "rms_err_l",
        "separation error",
        "RMS separation error",
        "RMS |l − l_d| [px]",
    ),
    (
        "rms_err_phi",
        "bearing error",
        "RMS bearing error",
        "RMS |φ − φ_d| [rad]",
    ),
    (
        "peak_err_l",
        "peak separation error",
        "peak separation error",
        "max |l − l_d| [px]",
    ),
    (
        "max_err_phi",
        "peak bearing error",
        "peak bearing error",
        "max |φ − φ_d| [rad]",
    ),
    (
        "final_err_l",
        "final separation error",
        "final separation error",
        "final l − l_d [px]",
    ),
    (
        "final_err_phi",
        "final bearing error",
        "final bearing error",
        "final φ − φ_d [rad]",
    ),
    (
        "settling_time_s",
        "settling time",
        "settling time",
        "settling time [s]",
    ),
    (
        "loss_seen",
        "messages lost",
        "share of messages lost",
        "messages lost [fraction]",
    ),
    (
        "mean_delay_ms",
        "mean delay",
        "mean delay",
        "mean delay [ms]",
    ),
    (
        "max_delay_ms",
        "largest delay",
        "largest delay",
        "max delay [ms]",
    ),
    (
        "longest_outage_s",
        "longest outage",
        "longest outage",
        "longest outage [s]",
    ),
    (
        "leader_final_tracking_err",
        "leader's final tracking error",
        "leader's final tracking error",
        "leader final tracking error [px]",
    ),
    (
        "leader_max_tracking_err",
        "leader's largest tracking error",
        "leader's largest tracking error",
        "leader max tracking error [px]",
    ),
];

/// Metrics drawn in pairs in `sweep-lines`: a separation error and its bearing error.
const COMPANIONS: [(&str, &str); 3] = [
    ("rms_err_l", "rms_err_phi"),
    ("peak_err_l", "max_err_phi"),
    ("final_err_l", "final_err_phi"),
];

/// The column the lines figure draws beside `metric`, if it has one.
pub(super) fn companion(metric: &str) -> Option<&'static str> {
    COMPANIONS.iter().find_map(|(a, b)| {
        if *a == metric {
            Some(*b)
        } else if *b == metric {
            Some(*a)
        } else {
            None
        }
    })
}

/// How a figure names a metric column.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(super) struct MetricName {
    /// The column.
    pub(super) column: String,
    /// A panel's caption: `separation error`.
    pub(super) caption: String,
    /// A title's noun: `RMS separation error`.
    pub(super) noun: String,
    /// The value axis: `RMS |l − l_d| [px]`.
    pub(super) label: String,
}

impl MetricName {
    /// The names of the metric `column` (a column unknown here is named by itself and the unit
    /// of its suffix).
    pub(super) fn of(column: &str) -> Self {
        if let Some((c, caption, noun, label)) = METRICS.iter().find(|m| m.0 == column) {
            return Self {
                column: (*c).to_owned(),
                caption: (*caption).to_owned(),
                noun: (*noun).to_owned(),
                label: (*label).to_owned(),
            };
        }
        Self {
            column: column.to_owned(),
            caption: column.to_owned(),
            noun: column.to_owned(),
            label: axis_label(column),
        }
    }
}

/// `latency_ms` -> (`latency`, `ms`); `longest_outage_s` -> (`longest_outage`, `s`); a name
/// without a unit suffix -> (name, None).
fn split_unit(column: &str) -> (&str, Option<&'static str>) {
    for (suffix, unit) in [("_ms", "ms"), ("_s", "s")] {
        if let Some(stem) = column.strip_suffix(suffix).filter(|s| !s.is_empty()) {
            return (stem, Some(unit));
        }
    }
    (column, None)
}

/// An axis column as an axis label: `latency [ms]`, `formation.followers`; `loss` is the
/// Bernoulli loss probability of every link.
pub(super) fn axis_label(column: &str) -> String {
    if column == "loss" {
        return "Bernoulli loss probability".to_owned();
    }
    match split_unit(column) {
        (stem, Some(unit)) => format!("{stem} [{unit}]"),
        (stem, None) => stem.to_owned(),
    }
}

/// An axis column in running text: `latency`, `loss`, `formation.followers`.
pub(super) fn short_name(column: &str) -> &str {
    split_unit(column).0
}

/// The value `text` of the axis `column` in a legend: `20 ms` for a duration, `loss 0.1`,
/// `stale hold`.
pub(super) fn value_label(column: &str, text: &str) -> String {
    match split_unit(column) {
        (_, Some(unit)) => format!("{text} {unit}"),
        (stem, None) => format!("{stem} {text}"),
    }
}

/// `value_label` in running text, always naming the axis: `latency 100 ms`, `loss 0`.
pub(super) fn value_phrase(column: &str, text: &str) -> String {
    match split_unit(column) {
        (stem, Some(unit)) => format!("{stem} {text} {unit}"),
        (stem, None) => format!("{stem} {text}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_in_ms_carry_their_unit_and_other_columns_their_name() {
        assert_eq!(axis_label("latency_ms"), "latency [ms]");
        assert_eq!(axis_label("formation.followers"), "formation.followers");
        assert_eq!(value_label("latency_ms", "20"), "20 ms");
        assert_eq!(value_label("stale", "hold"), "stale hold");
        assert_eq!(value_phrase("latency_ms", "100"), "latency 100 ms");
        assert_eq!(short_name("jitter_ms"), "jitter");
        assert_eq!(MetricName::of("time_to_band_s").label, "time_to_band [s]");
    }

    #[test]
    fn the_separation_and_bearing_errors_pair_both_ways() {
        assert_eq!(companion("rms_err_l"), Some("rms_err_phi"));
        assert_eq!(companion("rms_err_phi"), Some("rms_err_l"));
        assert_eq!(companion("settling_time_s"), None);
    }
}
