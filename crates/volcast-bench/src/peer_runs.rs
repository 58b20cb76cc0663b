//! `volcast bench peers --runs N`: the whole peer comparison repeated, and the streaming
//! engine's ratio to VTK's fixed-point mapper summarised per setting and dataset as the
//! median and range over the runs.
//!
//! A single run misleads on a shared machine: VTK's own frame time moves by a quarter
//! between runs (docs/performance.md), more than most changes volcast measures. The
//! targets are judged on the median.

use std::fmt::Write as _;

use serde::Serialize;

use crate::peers::PeersReport;
use crate::summary::median;

/// The renderer whose ratio the targets are about.
const STREAMING: &str = "volcast streaming";
/// The speed target: at most this fraction of VTK's frame time.
pub const TARGET: f64 = 1.0 / 3.0;

/// One setting and dataset over the runs.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct RunsRow {
    pub setting: String,
    pub dataset: String,
    /// Streaming ÷ VTK fixed-point (wall clock) of each run, in run order.
    pub ratios: Vec<f64>,
    pub median: f64,
    pub min: f64,
    pub max: f64,
    /// The median within [`TARGET`].
    pub met: bool,
    /// Runs within the target.
    pub runs_met: usize,
}

/// The rows of `reports` (runs of the same configuration), in the first run's order.
/// A setting or dataset some run lacks a ratio for is summarised over the others.
pub fn summarise(reports: &[PeersReport]) -> Vec<RunsRow> {
    let mut keys: Vec<(String, String)> = Vec::new();
    for r in reports {
        for st in &r.settings {
            for d in &st.datasets {
                let k = (st.setting.name.clone(), d.name.clone());
                if !keys.contains(&k) {
                    keys.push(k);
                }
            }
        }
    }
    keys.into_iter()
        .filter_map(|(setting, dataset)| {
            let ratios: Vec<f64> = reports
                .iter()
                .filter_map(|r| ratio_of(r, &setting, &dataset))
                .collect();
            row(setting, dataset, ratios)
        })
        .collect()
}

fn ratio_of(r: &PeersReport, setting: &str, dataset: &str) -> Option<f64> {
    let st = r.settings.iter().find(|s| s.setting.name == setting)?;
    let d = st.datasets.iter().find(|d| d.name == dataset)?;
    d.rows
        .iter()
        .find(|row| row.renderer == STREAMING)?
        .ratio_to_vtk_fixed
}

/// The summary of one setting and dataset's ratios; `None` without any.
pub fn row(setting: String, dataset: String, ratios: Vec<f64>) -> Option<RunsRow> {
    let median = median(&ratios)?;
    let min = ratios.iter().copied().fold(f64::INFINITY, f64::min);
    let max = ratios.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    Some(RunsRow {
        setting,
        dataset,
        median,
        min,
        max,
        met: median <= TARGET,
        runs_met: ratios.iter().filter(|&&x| x <= TARGET).count(),
        ratios,
    })
}

/// The summary as Markdown: one table, a line per setting and dataset.
pub fn markdown(command: &str, rows: &[RunsRow], runs: usize) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# volcast vs VTK over {runs} runs\n");
    let _ = writeln!(
        s,
        "`{command}`: the peer comparison run {runs} times in a row (each run's tables in \
         run-1/ … run-{runs}/). Streaming ÷ VTK fixed-point, wall clock: the median over the \
         runs, the range, and each run's value. Target ≤ 0.333, judged on the median.\n"
    );
    let _ = writeln!(
        s,
        "| setting | dataset | median | range | runs within target | per run |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    for r in rows {
        let per_run: Vec<String> = r.ratios.iter().map(|x| format!("{x:.3}")).collect();
        let _ = writeln!(
            s,
            "| {} | {} | {:.3} ({}) | {:.3}–{:.3} | {} of {} | {} |",
            r.setting,
            r.dataset,
            r.median,
            if r.met { "met" } else { "missed" },
            r.min,
            r.max,
            r.runs_met,
            r.ratios.len(),
            per_run.join(", ")
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_range_and_verdict_of_three_runs() {
        let r = row("a".into(), "foot".into(), vec![0.513, 0.570, 0.535]).unwrap();
        assert_eq!((r.median, r.min, r.max), (0.535, 0.513, 0.570));
        assert!(!r.met);
        assert_eq!(r.runs_met, 0);
        // Met by the median although one run missed.
        let r = row("b".into(), "foot".into(), vec![0.341, 0.331, 0.315]).unwrap();
        assert_eq!(r.median, 0.331);
        assert!(r.met);
        assert_eq!(r.runs_met, 2);
        // An even count takes the mean of the middle two.
        let r = row("a".into(), "fuel".into(), vec![0.2, 0.1, 0.4, 0.3]).unwrap();
        assert!((r.median - 0.25).abs() < 1e-12, "{}", r.median);
        assert!(row("a".into(), "x".into(), vec![]).is_none());
    }

    fn report(ratios: &[(&str, &str, f64)]) -> PeersReport {
        use crate::peers::{default_settings, PeerDataset, PeerRow, PeerSettingReport};
        let peer_row = |renderer: &str, ratio: f64| PeerRow {
            renderer: renderer.into(),
            available: true,
            error: None,
            median_ms: Some(ratio),
            median_cpu_ms: None,
            cpu_ratio_to_vtk_fixed: None,
            per_view_ms: vec![],
            ratio_to_vtk_fixed: Some(ratio),
            psnr_min_db: None,
            psnr_median_db: None,
        };
        let settings = default_settings()
            .into_iter()
            .map(|setting| PeerSettingReport {
                datasets: ratios
                    .iter()
                    .filter(|(s, _, _)| *s == setting.name)
                    .map(|(_, d, r)| PeerDataset {
                        name: d.to_string(),
                        dims: [1, 1, 1],
                        upsampled_from: None,
                        // The reference's row comes first: the streaming row is found by name.
                        rows: vec![peer_row("volcast reference", 9.0), peer_row(STREAMING, *r)],
                    })
                    .collect(),
                setting,
            })
            .collect();
        PeersReport {
            protocol: "peers",
            command: "test".into(),
            machine: crate::system::MachineInfo::detect(),
            views: 1,
            seed: 1,
            repeats: 1,
            threads: Some(2),
            layout: "linear".into(),
            vtk: None,
            settings,
            charts: vec![],
            notes: vec![],
        }
    }

    #[test]
    fn runs_are_summarised_per_setting_and_dataset_from_the_streaming_rows() {
        let runs = [
            report(&[
                ("a", "foot", 0.5),
                ("a", "engine", 0.4),
                ("b", "foot", 0.34),
            ]),
            report(&[
                ("a", "foot", 0.6),
                ("a", "engine", 0.3),
                ("b", "foot", 0.30),
            ]),
            // A run without engine (say, its file went missing) leaves engine two runs.
            report(&[("a", "foot", 0.55), ("b", "foot", 0.32)]),
        ];
        let rows = summarise(&runs);
        let got: Vec<(&str, &str, f64, usize)> = rows
            .iter()
            .map(|r| {
                (
                    r.setting.as_str(),
                    r.dataset.as_str(),
                    r.median,
                    r.ratios.len(),
                )
            })
            .collect();
        assert_eq!(
            got,
            vec![
                ("a", "foot", 0.55, 3),
                ("a", "engine", 0.35, 2),
                ("b", "foot", 0.32, 3)
            ]
        );
        assert!(!rows[0].met && rows[2].met);
        assert_eq!(rows[1].runs_met, 1);
    }

    #[test]
    fn markdown_lists_every_row_with_its_runs() {
        let rows = vec![
            row("a".into(), "engine".into(), vec![0.452, 0.431, 0.439]).unwrap(),
            row("b".into(), "engine".into(), vec![0.295, 0.294, 0.307]).unwrap(),
        ];
        let md = markdown("volcast bench peers --runs 3", &rows, 3);
        assert!(md.contains(
            "| a | engine | 0.439 (missed) | 0.431–0.452 | 0 of 3 | 0.452, 0.431, 0.439 |"
        ));
        assert!(md.contains("| b | engine | 0.295 (met) | 0.294–0.307 | 3 of 3 |"));
    }
}
