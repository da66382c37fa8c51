//! Accuracy against cost: settings with an error (against a high-accuracy
//! reference) and a cost on a deterministic axis (steps, particle steps,
//! contact updates), their Pareto front, the cheapest setting within a
//! tolerance, and the log–log plot with the default setting marked.

use super::svg::{Plot, Series, Style};

/// One setting.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Setting {
    /// Family (drawn as one series), e.g. "explicit".
    pub group: String,
    pub label: String,
    pub cost: f64,
    pub error: f64,
    /// The setting the defaults use.
    pub default: bool,
}

/// Indices of the settings on the Pareto front (no other setting is at
/// most as costly and at most as wrong, and strictly better in one), by
/// increasing cost.
pub(crate) fn front(s: &[Setting]) -> Vec<usize> {
    let dominated = |i: usize| {
        s.iter().enumerate().any(|(j, o)| j != i && o.cost <= s[i].cost && o.error <= s[i].error && (o.cost < s[i].cost || o.error < s[i].error))
    };
    let mut f: Vec<usize> = (0..s.len()).filter(|&i| !dominated(i)).collect();
    f.sort_by(|&a, &b| s[a].cost.total_cmp(&s[b].cost).then(s[a].error.total_cmp(&s[b].error)).then(a.cmp(&b)));
    f
}

/// The cheapest setting with error ≤ `tol` (ties: the smaller error, then the first).
pub(crate) fn cheapest_within(s: &[Setting], tol: f64) -> Option<usize> {
    (0..s.len()).filter(|&i| s[i].error <= tol).min_by(|&a, &b| s[a].cost.total_cmp(&s[b].cost).then(s[a].error.total_cmp(&s[b].error)).then(a.cmp(&b)))
}

/// Errors below this are drawn at it on the log axis.
pub(crate) const ERROR_FLOOR: f64 = 1e-12;

/// The Pareto plot: one marker series per group (in first-seen order), the
/// front as a line, the default setting ringed, the tolerance dashed.
pub(crate) fn plot(title: String, x_label: &str, y_label: &str, s: &[Setting], tol: f64) -> Plot {
    let pt = |x: &Setting| (x.cost, x.error.max(ERROR_FLOOR));
    let mut groups: Vec<&str> = Vec::new();
    for x in s {
        if !groups.contains(&x.group.as_str()) {
            groups.push(&x.group);
        }
    }
    let mut series: Vec<Series> =
        groups.iter().map(|g| Series::new(*g, s.iter().filter(|x| x.group == *g).map(pt).collect(), Style::Markers)).collect();
    series.push(Series::new("Pareto front", front(s).into_iter().map(|i| pt(&s[i])).collect(), Style::Line));
    series.push(Series::new("default setting", s.iter().filter(|x| x.default).map(pt).collect(), Style::LineMarkers));
    let (lo, hi) = s.iter().fold((f64::INFINITY, 0.0_f64), |(a, b), x| (a.min(x.cost), b.max(x.cost)));
    series.push(Series::new(format!("tolerance {tol:e}"), vec![(lo, tol), (hi, tol)], Style::Dashed));
    Plot { title, x_label: x_label.into(), y_label: y_label.into(), log_x: true, log_y: true, series, ..Default::default() }
}

/// The Markdown table of the settings, marking the default, the front and the cheapest within `tol`.
pub(crate) fn markdown(s: &[Setting], tol: f64, cost_name: &str) -> String {
    let f = front(s);
    let best = cheapest_within(s, tol);
    let mut md = format!("| setting | {cost_name} | error | on the Pareto front |\n|---|---|---|---|\n");
    for (i, x) in s.iter().enumerate() {
        md.push_str(&format!(
            "| {}{}{} | {:.4e} | {:.2e} | {} |\n",
            x.label,
            if x.default { " (**default**)" } else { "" },
            if best == Some(i) { " (cheapest within tolerance)" } else { "" },
            x.cost,
            x.error,
            if f.contains(&i) { "yes" } else { "" }
        ));
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(cost: f64, error: f64) -> Setting {
        Setting { group: "g".into(), label: format!("{cost}/{error}"), cost, error, default: false }
    }

    #[test]
    fn front_drops_dominated_settings() {
        let v = vec![s(10.0, 0.1), s(5.0, 0.2), s(20.0, 0.01), s(12.0, 0.2), s(5.0, 0.3)];
        assert_eq!(front(&v), vec![1, 0, 2]);
    }

    #[test]
    fn cheapest_within_tolerance() {
        let v = vec![s(10.0, 0.1), s(5.0, 0.2), s(20.0, 0.01)];
        assert_eq!(cheapest_within(&v, 0.15), Some(0));
        assert_eq!(cheapest_within(&v, 0.5), Some(1));
        assert_eq!(cheapest_within(&v, 0.001), None);
    }

    #[test]
    fn plot_marks_the_default() {
        let mut v = vec![s(10.0, 0.1), s(5.0, 0.0)];
        v[0].default = true;
        let p = plot("t".into(), "x", "y", &v, 0.05);
        let d = p.series.iter().find(|x| x.label == "default setting").unwrap();
        assert_eq!(d.points, vec![(10.0, 0.1)]);
        // A zero error is drawn at the floor of the log axis.
        assert!(p.series[0].points.contains(&(5.0, ERROR_FLOOR)));
    }
}
