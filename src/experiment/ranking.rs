//! Tables of a search's results: its combinations (a sweep's) or curves (a grid
//! search's) ranked by mean accumulated reward, and a key's marginal means, for the
//! summaries and figures.

use super::jsonl::EpisodeLine;
use super::metric::Metric;

/// Mean ± std of the final accumulated reward of one curve.
#[derive(Debug, Clone, PartialEq)]
pub struct CurveResult {
    pub alpha: f64,
    pub beta: f64,
    pub runs: usize,
    pub mean: f64,
    /// Sample standard deviation (n − 1; 0 for one run).
    pub std: f64,
    pub mean_simulations: f64,
}

/// Results per curve, best mean accumulated reward first.
pub fn rank_curves(episodes: &[EpisodeLine]) -> Vec<CurveResult> {
    rank_curves_by(episodes, Metric::AccumulatedReward)
}

/// Results per curve, best mean `metric` first (`mean` and `std` are then the metric's,
/// over the episodes that have it).
pub fn rank_curves_by(episodes: &[EpisodeLine], metric: Metric) -> Vec<CurveResult> {
    let mut groups: Vec<((f64, f64), Vec<&EpisodeLine>)> = Vec::new();
    for e in episodes {
        let curve = (e.alpha.unwrap_or(f64::NAN), e.beta.unwrap_or(f64::NAN));
        match groups.iter_mut().find(|(k, _)| *k == curve) {
            Some((_, v)) => v.push(e),
            None => groups.push((curve, vec![e])),
        }
    }
    let mut out: Vec<CurveResult> = groups
        .into_iter()
        .map(|((alpha, beta), v)| {
            let n = v.len() as f64;
            let (mean, std) = crate::stats::mean_std(v.iter().filter_map(|e| metric.of_line(e)));
            CurveResult {
                alpha,
                beta,
                runs: v.len(),
                mean,
                std,
                mean_simulations: v.iter().map(|e| e.total_simulations as f64).sum::<f64>() / n,
            }
        })
        .collect();
    out.sort_by(|a, b| metric.best_first(a.mean, b.mean));
    out
}

/// A markdown table of the `top` best curves, plus the linear curve (1, 1) if present;
/// for a sweep's lines (with `params`), [`sweep_table`].
/// Ranked by `metric`.
pub fn top_table(episodes: &[EpisodeLine], top: usize, metric: Metric) -> String {
    if episodes.iter().any(|e| e.params.is_some()) {
        return sweep_table(episodes, top, metric);
    }
    let ranked = rank_curves_by(episodes, metric);
    let mut s = format!(
        "| rank | alpha | beta | {} (mean ± std) | runs | mean simulations |\n|---|---|---|---|---|---|\n",
        metric.label()
    );
    for (i, c) in ranked.iter().enumerate() {
        let linear = c.alpha == 1.0 && c.beta == 1.0;
        if i < top || linear {
            s.push_str(&format!(
                "| {}{} | {} | {} | {:.3} ± {:.3} | {} | {:.0} |\n",
                i + 1,
                if linear { " (linear)" } else { "" },
                c.alpha,
                c.beta,
                c.mean,
                c.std,
                c.runs,
                c.mean_simulations
            ));
        }
    }
    s
}

/// One combination's results over its seeds.
#[derive(Debug, Clone)]
pub struct ComboResult {
    /// The combination's parameters (as written in the lines).
    pub params: serde_json::Map<String, serde_json::Value>,
    pub runs: usize,
    pub mean: f64,
    pub std: f64,
    pub mean_simulations: f64,
    pub mean_map_rmse: Option<f64>,
    /// (seed, accumulated reward), for paired comparisons.
    pub rewards: Vec<(u64, f64)>,
    /// The ranking metric's mean and (seed, value) (the reward's where it is the metric).
    pub metric_mean: f64,
    pub metric_values: Vec<(u64, f64)>,
}

/// Results per combination of a sweep's lines, best mean `metric` first.
pub fn rank_combos(episodes: &[EpisodeLine], metric: Metric) -> Vec<ComboResult> {
    let mut groups: Vec<(
        serde_json::Map<String, serde_json::Value>,
        Vec<&EpisodeLine>,
    )> = Vec::new();
    for e in episodes {
        let p = e.params.clone().unwrap_or_default();
        match groups.iter_mut().find(|(k, _)| *k == p) {
            Some((_, v)) => v.push(e),
            None => groups.push((p, vec![e])),
        }
    }
    let mut out: Vec<ComboResult> = groups
        .into_iter()
        .map(|(params, v)| {
            let (mean, std) = crate::stats::mean_std(v.iter().map(|e| e.accumulated_reward));
            let maps: Vec<f64> = v.iter().filter_map(|e| e.map_rmse).collect();
            ComboResult {
                params,
                runs: v.len(),
                mean,
                std,
                mean_simulations: v.iter().map(|e| e.total_simulations as f64).sum::<f64>()
                    / v.len() as f64,
                mean_map_rmse: (!maps.is_empty())
                    .then(|| maps.iter().sum::<f64>() / maps.len() as f64),
                rewards: v.iter().map(|e| (e.seed, e.accumulated_reward)).collect(),
                metric_mean: crate::stats::mean_std(v.iter().filter_map(|e| metric.of_line(e))).0,
                metric_values: v
                    .iter()
                    .filter_map(|e| Some((e.seed, metric.of_line(e)?)))
                    .collect(),
            }
        })
        .collect();
    out.sort_by(|a, b| metric.best_first(a.metric_mean, b.metric_mean));
    out
}

/// A JSON parameter value as a table cell.
fn json_text(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// A markdown table of the `top` best combinations, each with its paired difference to
/// the best over their common seeds, ranked by `metric` (with its own column where it is
/// not the accumulated reward).
pub fn sweep_table(episodes: &[EpisodeLine], top: usize, metric: Metric) -> String {
    let ranked = rank_combos(episodes, metric);
    let by_reward = metric == Metric::AccumulatedReward;
    let keys: Vec<String> = ranked
        .first()
        .map(|c| c.params.keys().cloned().collect())
        .unwrap_or_default();
    let mut s = String::from("| rank |");
    for k in &keys {
        s.push_str(&format!(" `{k}` |"));
    }
    if !by_reward {
        s.push_str(&format!(" {} (mean) |", metric.label()));
    }
    s.push_str(&format!(
        " accumulated reward (mean ± std) | Δ {} to rank 1 (paired 95 % CI) | map RMSE (mean) | runs | mean simulations |\n|---|",
        if by_reward { "" } else { metric.label() }
    ).replace("Δ  to", "Δ to"));
    s.push_str(&"---|".repeat(keys.len() + 5 + usize::from(!by_reward)));
    s.push('\n');
    let best = ranked.first();
    for (i, c) in ranked.iter().enumerate().take(top) {
        s.push_str(&format!("| {} |", i + 1));
        for k in &keys {
            s.push_str(&format!(
                " {} |",
                c.params.get(k).map_or("".into(), json_text)
            ));
        }
        if !by_reward {
            s.push_str(&format!(" {:.4} |", c.metric_mean));
        }
        let delta = match best {
            Some(b) if i > 0 => {
                let pairs: Vec<(f64, f64)> = c
                    .metric_values
                    .iter()
                    .filter_map(|&(seed, r)| {
                        b.metric_values
                            .iter()
                            .find(|x| x.0 == seed)
                            .map(|x| (r, x.1))
                    })
                    .collect();
                crate::stats::PairedDiff::of(&pairs).map_or("—".into(), |p| p.display())
            }
            _ => "(best)".into(),
        };
        s.push_str(&format!(
            " {:.3} ± {:.3} | {delta} | {} | {} | {:.0} |\n",
            c.mean,
            c.std,
            c.mean_map_rmse.map_or("—".into(), |m| format!("{m:.4}")),
            c.runs,
            c.mean_simulations
        ));
    }
    s
}

/// Mean ± std over every line of each value of `key` (marginal over the other keys), in
/// the order the values first appear; numeric values only (others are skipped).
pub fn marginal(
    episodes: &[EpisodeLine],
    key: &str,
    metric: fn(&EpisodeLine) -> Option<f64>,
) -> Vec<(f64, f64, f64)> {
    let mut groups: Vec<(f64, Vec<f64>)> = Vec::new();
    for e in episodes {
        let Some(x) = e
            .params
            .as_ref()
            .and_then(|p| p.get(key))
            .and_then(|v| v.as_f64())
        else {
            continue;
        };
        let Some(y) = metric(e) else { continue };
        match groups.iter_mut().find(|(k, _)| *k == x) {
            Some((_, v)) => v.push(y),
            None => groups.push((x, vec![y])),
        }
    }
    let mut out: Vec<(f64, f64, f64)> = groups
        .into_iter()
        .map(|(x, v)| {
            let (m, s) = crate::stats::mean_std(v.iter().copied());
            (x, m, s)
        })
        .collect();
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}
