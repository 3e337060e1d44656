//! Taking an iceoryx2 prefix chosen in advance (`--iox-prefix`) for a run.
//!
//! The prefix is refused while a node of the project's own processes is alive under it (another
//! run). Outside nodes (taps and controllers that wait for the run, docs/protocol.md) are left
//! alone, with their files; what dead nodes left is removed through iceoryx2's own clean-up of
//! dead nodes, and then every other file of the prefix. The files themselves are
//! [`super::cleanup`]'s.

use super::cleanup::{
    NODE_DIR, SHM_DIR, automatic_prefix, management_segment_prefix, remove_management_segments,
};
use crate::run::{LiveError, ProcessError, RunError};
use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::prelude::*;
use ipc_types::iox;
use std::path::Path;

/// Whether a node named `name` is one of the project's processes: the orchestrator, the plant,
/// an agent process (`agent-<k>`), a host bridge (`bridge-<host>`) or a host's stand-in (`host`).
pub fn is_run_node(name: &str) -> bool {
    matches!(name, "orchestrator" | "plant" | "host")
        || name.starts_with("agent-")
        || name.starts_with("bridge-")
}

/// The nodes alive under a prefix: the run's (`name (id)`) and the outsiders' (decimal ids).
#[derive(Debug, Default)]
struct Nodes {
    run: Vec<String>,
    outside: Vec<String>,
}

/// Takes `prefix` for this run: refused with [`LiveError::PrefixLive`] while a run's node is alive
/// under it; otherwise dead nodes' resources and every file of the prefix but the live
/// outsiders' are removed.
pub fn claim_prefix(prefix: &str) -> Result<(), RunError> {
    let cfg = iox::config(prefix).map_err(|e| ProcessError::from(LiveError::Config(e)))?;
    let (nodes, _) = list_and_clean(&cfg).map_err(|detail| {
        ProcessError::from(LiveError::ListNodes {
            prefix: prefix.to_owned(),
            detail,
        })
    })?;
    if !nodes.run.is_empty() {
        return Err(ProcessError::from(LiveError::PrefixLive {
            prefix: prefix.to_owned(),
            nodes: nodes.run,
        })
        .into());
    }
    super::cleanup::remove_files_with_prefix_but(prefix, &nodes.outside);
    Ok(())
}

/// Lists the nodes of `cfg`'s prefix, removing the resources of the dead ones; also returns how
/// many of those were removed whole.
fn list_and_clean(cfg: &iceoryx2::config::Config) -> Result<(Nodes, usize), String> {
    let mut nodes = Nodes::default();
    let mut dead = Vec::new();
    Node::<ipc::Service>::list(cfg, |state| {
        match state {
            NodeState::Alive(v) => {
                let name = v
                    .details()
                    .as_ref()
                    .map_or_else(|| "?".to_string(), |d| d.name().as_str().to_string());
                let id = v.id().value().to_string();
                if is_run_node(&name) {
                    nodes.run.push(format!("{name} ({id})"));
                } else {
                    nodes.outside.push(id);
                }
            }
            NodeState::Dead(v) => dead.push(v),
            NodeState::Inaccessible(id) | NodeState::Undefined(id) => {
                nodes.outside.push(id.value().to_string());
            }
        }
        CallbackProgression::Continue
    })
    .map_err(|e| format!("{e:?}"))?;
    // What a failed removal leaves, the removal of the prefix's files takes (when claimed).
    let cleaned = dead
        .into_iter()
        .filter_map(|d| d.try_remove_stale_resources().ok())
        .count();
    Ok((nodes, cleaned))
}

/// Removes, through iceoryx2's clean-up of dead nodes, what dead nodes left under prefixes chosen
/// in advance: an outside controller that came after its run had ended and was killed, say. Such
/// a prefix may never be claimed again, so no later run would remove them otherwise. A prefix
/// with no node left loses its management segment too ([`remove_management_segments`]).
/// Automatic prefixes
/// (`fm_<pid>_<seq>_`) are left to [`super::remove_stale_runs`]. Returns how many dead nodes were
/// cleaned up.
pub fn remove_dead_nodes_of_chosen_prefixes() -> usize {
    let mut cleaned = 0;
    for prefix in chosen_prefixes(&[Path::new(NODE_DIR), Path::new(SHM_DIR)]) {
        let Ok(cfg) = iox::config(&prefix) else {
            continue;
        };
        let Ok((nodes, n)) = list_and_clean(&cfg) else {
            continue;
        };
        cleaned += n;
        if nodes.run.is_empty() && nodes.outside.is_empty() {
            remove_management_segments(&prefix);
        }
    }
    cleaned
}

/// The prefixes, each once, of the monitor tokens and management segments in `dirs` that are not
/// automatic ones.
fn chosen_prefixes(dirs: &[&Path]) -> Vec<String> {
    let mut out: Vec<String> = dirs
        .iter()
        .filter_map(|d| std::fs::read_dir(d).ok())
        .flat_map(std::iter::Iterator::flatten)
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let prefix = match name.strip_suffix(".node_monitor") {
                Some(stem) => {
                    let p = stem.trim_end_matches(|c: char| c.is_ascii_digit());
                    (p.len() < stem.len()).then_some(p)?
                }
                None => management_segment_prefix(&name)?,
            };
            (!prefix.is_empty() && !is_automatic(prefix)).then(|| prefix.to_owned())
        })
        .collect();
    out.sort();
    out.dedup();
    out
}

/// Whether `prefix` is an automatic one, `fm_<pid>_<seq>_` ([`automatic_prefix`]).
fn is_automatic(prefix: &str) -> bool {
    automatic_prefix(prefix).is_some_and(|(_, p)| p == prefix)
}

#[cfg(test)]
mod tests {
    use super::{
        automatic_prefix, chosen_prefixes, is_automatic, is_run_node, management_segment_prefix,
    };

    #[test]
    fn the_chosen_prefixes_are_read_off_the_monitor_tokens_and_automatic_ones_left_out() {
        let d = std::env::temp_dir().join(format!("claim-test-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        for f in [
            "demo_1234.node_monitor",
            "demo_99.node_monitor",
            "live_7_tap_5.node_monitor",
            "fm_12_3_77.node_monitor",
            "other_55.details",
            "123.node_monitor",
            "seg_9204dd183d1c4d8e1ff592a30766ffa6765aa8b5_node.0_10_0.global_mgmt",
            "fm_1_2_9204dd183d1c4d8e1ff592a30766ffa6765aa8b5_node.0_10_0.global_mgmt",
            "short_9204dd_node.0_10_0.global_mgmt",
        ] {
            std::fs::write(d.join(f), b"").unwrap();
        }
        assert_eq!(
            chosen_prefixes(&[d.as_path()]),
            ["demo_", "live_7_tap_", "seg_"]
        );
        std::fs::remove_dir_all(&d).unwrap();
        assert!(is_automatic("fm_12_3_"));
        assert_eq!(
            automatic_prefix("fm_12_3_abc.node_monitor"),
            Some((12, "fm_12_3_"))
        );
        assert_eq!(
            automatic_prefix("fm_12_3"),
            None,
            "no `_` after the sequence"
        );
        assert_eq!(automatic_prefix("fm_x_3_a"), None);
        assert!(!is_automatic("fm_12_3_x_") && !is_automatic("fm_12__") && !is_automatic("demo_"));
        let hash = "9204dd183d1c4d8e1ff592a30766ffa6765aa8b5";
        let seg = |p: &str| format!("{p}{hash}_node.0_10_0.global_mgmt");
        assert_eq!(management_segment_prefix(&seg("a_b_")), Some("a_b_"));
        assert_eq!(management_segment_prefix(&seg("")), Some(""));
        assert_eq!(management_segment_prefix(&format!("a_{hash}_node.x")), None);
        assert_eq!(management_segment_prefix("a_xyz_node.0.global_mgmt"), None);
    }

    #[test]
    fn the_projects_nodes_are_the_runs_and_every_other_name_is_an_outsider() {
        for n in [
            "orchestrator",
            "plant",
            "host",
            "agent-0",
            "agent-12",
            "bridge-host1",
        ] {
            assert!(is_run_node(n), "{n}");
        }
        for n in ["my-tap", "tap", "external-1", "planter", "agent", "?"] {
            assert!(!is_run_node(n), "{n}");
        }
    }
}
