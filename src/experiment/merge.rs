//! Merging the results files of a search's shards into one (`gpomcp merge`): the inputs
//! must be of one configuration and backend, complete (no line cut short), disjoint, and
//! — unless a partial merge is asked for — cover every job of the search.

use std::path::{Path, PathBuf};

use super::jsonl::{EpisodeLine, Header};
use super::results_file::{
    check_identity, check_rows, coverage, file_text, job_list, load, ResultsError,
};

/// A path with its existing part resolved (symlinks, `.`, `..`) and the rest, which does
/// not exist yet, appended as written (`..` taken lexically): two spellings of one file
/// resolve alike, whether or not it exists.
fn resolved(p: &Path) -> PathBuf {
    use std::path::Component;
    let comps: Vec<Component> = p.components().collect();
    for k in (0..=comps.len()).rev() {
        let prefix: PathBuf = if k == 0 {
            PathBuf::from(".")
        } else {
            comps[..k].iter().collect()
        };
        if let Ok(mut base) = prefix.canonicalize() {
            for c in &comps[k..] {
                match c {
                    Component::ParentDir => {
                        base.pop();
                    }
                    Component::CurDir => {}
                    other => base.push(other.as_os_str()),
                }
            }
            return base;
        }
    }
    p.to_path_buf()
}

/// Whether two existing paths are one file (a hard link too).
#[cfg(unix)]
fn same_inode(a: &Path, b: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
        _ => false,
    }
}

#[cfg(not(unix))]
fn same_inode(_: &Path, _: &Path) -> bool {
    false
}

/// Refuses a merge output that is one of its inputs (through any spelling: `./`, `..`, a
/// symlink, a hard link), before anything is written: the merged file would replace a
/// shard's own results.
pub fn check_out_not_input(inputs: &[PathBuf], out: &Path) -> Result<(), ResultsError> {
    let target = resolved(out);
    for input in inputs {
        if resolved(input) == target || same_inode(input, out) {
            return Err(ResultsError::OutIsInput {
                out: out.to_path_buf(),
                input: input.clone(),
            });
        }
    }
    Ok(())
}

/// What [`merge`] wrote.
#[derive(Debug, Clone)]
pub struct Merged {
    /// The merged episodes, sorted by key.
    pub episodes: Vec<EpisodeLine>,
    /// What the caller should tell the user, one line each (a partial merge's count, a
    /// completeness that could not be checked): the library prints nothing itself.
    pub notes: Vec<String>,
}

/// Combines the results files `inputs` (shards of one search) into `out`, refusing files
/// of different configurations or backends and episodes that appear in more than one
/// file, and — unless `partial` — a union that misses some of the search's jobs. Returns
/// the merged episodes, sorted by key, with the notes to show.
pub fn merge(inputs: &[PathBuf], out: &Path, partial: bool) -> Result<Merged, ResultsError> {
    check_out_not_input(inputs, out)?;
    let Inputs {
        header: mut h,
        list,
        mut episodes,
        parts,
    } = read_inputs(inputs, out)?;
    // Known jobs count from the configuration itself (the header's `jobs` is not part of
    // its fingerprint).
    if let Some(list) = &list {
        h.jobs = Some(list.jobs.len() as u64);
    }
    let mut notes = Vec::new();
    let complete = match h.jobs {
        Some(jobs) => {
            let present = episodes.len();
            if (present as u64) < jobs {
                let detail = missing_detail(jobs, &parts);
                if !partial {
                    return Err(ResultsError::Incomplete {
                        present,
                        jobs,
                        missing: jobs - present as u64,
                        detail,
                    });
                }
                notes.push(format!(
                    "merge: partial: {present} of {jobs} jobs present ({detail})"
                ));
                false
            } else {
                true
            }
        }
        None => {
            notes.push("merge: the inputs do not record their job count (written by an older gpomcp): completeness not checked".into());
            true
        }
    };
    h.shard = if complete { "merged" } else { "partial" }.into();
    episodes.sort_by(|a, b| a.key.cmp(&b.key));
    crate::episode_files::write_atomic(out, &file_text(&h, &episodes)).map_err(|e| {
        ResultsError::Io {
            path: e.path,
            message: e.message,
        }
    })?;
    Ok(Merged { episodes, notes })
}

/// The inputs of a merge, read and checked against each other.
struct Inputs {
    /// The first input's header.
    header: Header,
    /// The first input's jobs (`None`: not known), which every input's lines are of.
    list: Option<super::sweep::JobList>,
    /// Every input's episodes, in input order.
    episodes: Vec<EpisodeLine>,
    /// (path, shard, episodes found) per input, for the completeness report.
    parts: Vec<(PathBuf, String, usize)>,
}

/// Reads every input, refusing one with a line cut short, one of another configuration
/// or backend than the first, a line that is not a job of the first's configuration (or
/// of its own shard), and an episode that is in two inputs.
fn read_inputs(inputs: &[PathBuf], out: &Path) -> Result<Inputs, ResultsError> {
    let mut header: Option<(PathBuf, Header)> = None;
    let mut list: Option<Option<super::sweep::JobList>> = None;
    let mut episodes: Vec<EpisodeLine> = Vec::new();
    let mut origin: std::collections::HashMap<String, PathBuf> = std::collections::HashMap::new();
    let mut parts: Vec<(PathBuf, String, usize)> = Vec::new();
    for path in inputs {
        let loaded = load(path)?;
        if loaded.truncated_tail || loaded.damaged_line.is_some() {
            return Err(ResultsError::Corrupt {
                path: path.clone(),
                line: loaded.damaged_line.unwrap_or(loaded.episodes.len() + 2),
                message: "a line was cut short; finish that shard with --resume first".into(),
            });
        }
        match &header {
            None => header = Some((path.clone(), loaded.header.clone())),
            Some((first, h)) => {
                check_identity(path, &loaded.header, h)?;
                // One hash, two texts: one of them was edited.
                if loaded.header.config != h.config {
                    return Err(ResultsError::Corrupt {
                        path: path.clone(),
                        line: 1,
                        message: format!(
                            "the header's configuration text differs from {}'s although their config_hash agrees (edited?)",
                            first.display()
                        ),
                    });
                }
            }
        }
        if list.is_none() {
            list = Some(job_list(path, &loaded.header)?);
        }
        if let Some(Some(list)) = &list {
            check_rows(path, &loaded, list, coverage(&loaded.header.shard))?;
        }
        parts.push((
            path.clone(),
            loaded.header.shard.clone(),
            loaded.episodes.len(),
        ));
        for e in loaded.episodes {
            if let Some(prev) = origin.insert(e.key.clone(), path.clone()) {
                return Err(ResultsError::Io {
                    path: path.clone(),
                    message: format!(
                        "episode {} is also in {}: shards overlap",
                        e.key,
                        prev.display()
                    ),
                });
            }
            episodes.push(e);
        }
    }
    let (_, header) = header.ok_or_else(|| ResultsError::Io {
        path: out.to_path_buf(),
        message: "no input results files".into(),
    })?;
    Ok(Inputs {
        header,
        list: list.flatten(),
        episodes,
        parts,
    })
}

/// Which jobs a union of shards misses: the residues no shard covers and the shards that
/// are themselves unfinished.
fn missing_detail(jobs: u64, parts: &[(PathBuf, String, usize)]) -> String {
    let shards: Vec<Option<super::spec::Shard>> =
        parts.iter().map(|(_, s, _)| coverage(s)).collect();
    let mut notes = Vec::new();
    if shards.iter().all(Option::is_some) {
        let covered = |i: u64| shards.iter().flatten().any(|s| s.contains(i as usize));
        let uncovered: Vec<u64> = (0..jobs).filter(|&i| !covered(i)).collect();
        if !uncovered.is_empty() {
            let shown: Vec<String> = uncovered.iter().take(8).map(u64::to_string).collect();
            notes.push(format!(
                "{} jobs in no shard given, job indices {}{}",
                uncovered.len(),
                shown.join(", "),
                if uncovered.len() > 8 { ", ..." } else { "" }
            ));
        }
    }
    for ((path, shard, found), s) in parts.iter().zip(&shards) {
        if let Some(s) = s {
            let expected = (0..jobs).filter(|&i| s.contains(i as usize)).count();
            if *found < expected {
                notes.push(format!(
                    "shard {shard} ({}) has {found} of its {expected}",
                    path.display()
                ));
            }
        }
    }
    if notes.is_empty() {
        "see the shards' headers".into()
    } else {
        notes.join("; ")
    }
}
