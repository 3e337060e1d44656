//! Which robots' controllers run on which host: `--hosts` and `--place`, checked and split.
//!
//! Hosts are named `host1`, `host2`, ... in `--hosts` order. Without `--place`, the robots are
//! dealt out in contiguous blocks over this machine and every host (sizes differ by at most one,
//! the smaller first): this machine keeps the leader (robot 0), the plant and the orchestrator,
//! so it gets the smaller share. With `--place host2=1-5,7` only the robots named go to those
//! hosts; the others stay here.

use std::collections::BTreeMap;

/// Why a placement cannot be used (bad input: exit 2, nothing started).
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum PlacementError {
    /// `--place` without `NAME=ROBOTS`.
    #[error("--place {0:?}: expected HOST=ROBOTS, e.g. host2=1-5,7")]
    Syntax(String),
    /// A robot list item that is neither a number nor a range `a-b` with `a <= b`.
    #[error("--place {spec:?}: {item:?} is neither a robot id nor a range a-b")]
    Robots {
        /// The whole spec.
        spec: String,
        /// The bad item.
        item: String,
    },
    /// A host name that `--hosts` does not define.
    #[error("--place names host {name:?}, but --hosts defines {known}")]
    UnknownHost {
        /// The name.
        name: String,
        /// The names there are.
        known: String,
    },
    /// A robot the scenario does not have.
    #[error("--place puts robot {robot} on {host}, but the scenario has robots 0..={last}")]
    UnknownRobot {
        /// The robot.
        robot: u32,
        /// Where it was put.
        host: String,
        /// The scenario's last robot.
        last: usize,
    },
    /// A robot put on two hosts, or on a host and `--external`.
    #[error("robot {0} is placed twice (on two hosts, or on a host and --external)")]
    Twice(u32),
    /// `--place` without `--hosts`.
    #[error("--place needs --hosts")]
    NoHosts,
    /// An endpoint that zenoh would not take.
    #[error(
        "endpoint {0:?}: an endpoint is tcp/ADDRESS:PORT (e.g. tcp/192.0.2.7:7447 or tcp/[::1]:7447)"
    )]
    Endpoint(String),
}

/// One host and the robots placed on it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HostPlan {
    /// `host1`, `host2`, ... in `--hosts` order.
    pub name: String,
    /// Its zenoh endpoint, e.g. `tcp/10.77.0.2:7447`.
    pub endpoint: String,
    /// Robots whose controllers run there, ascending.
    pub robots: Vec<u32>,
}

/// Checks a zenoh endpoint: `tcp/` then a host (or `[v6]`) and a port.
pub fn check_endpoint(e: &str) -> Result<(), PlacementError> {
    let bad = || PlacementError::Endpoint(e.to_string());
    let rest = e.strip_prefix("tcp/").ok_or_else(bad)?;
    let (host, port) = rest.rsplit_once(':').ok_or_else(bad)?;
    if host.is_empty() || port.parse::<u16>().is_err() || host.contains('/') {
        return Err(bad());
    }
    Ok(())
}

/// Robot ids of a list such as `1-5,7`.
fn parse_robots(spec: &str, list: &str) -> Result<Vec<u32>, PlacementError> {
    let mut out = Vec::new();
    for item in list.split(',') {
        let bad = || PlacementError::Robots {
            spec: spec.to_string(),
            item: item.to_string(),
        };
        let (a, b) = item.split_once('-').unwrap_or((item, item));
        let a: u32 = a.trim().parse().map_err(|_| bad())?;
        let b: u32 = b.trim().parse().map_err(|_| bad())?;
        if a > b {
            return Err(bad());
        }
        out.extend(a..=b);
    }
    Ok(out)
}

/// `(host name, robots)` of one `--place` value.
pub fn parse_place(spec: &str) -> Result<(String, Vec<u32>), PlacementError> {
    let (name, list) = spec
        .split_once('=')
        .filter(|(n, l)| !n.trim().is_empty() && !l.trim().is_empty())
        .ok_or_else(|| PlacementError::Syntax(spec.to_string()))?;
    Ok((name.trim().to_string(), parse_robots(spec, list)?))
}

/// Contiguous blocks of `0..n` over `parts` machines, sizes differing by at most one, the smaller
/// first.
fn blocks(n: usize, parts: usize) -> Vec<std::ops::Range<usize>> {
    let (base, extra) = (n / parts, n % parts);
    let mut start = 0;
    (0..parts)
        .map(|i| {
            let len = base + usize::from(i >= parts - extra);
            let r = start..start + len;
            start += len;
            r
        })
        .collect()
}

/// The hosts of a run of `n` robots and what each runs; hosts that get no robot are left out.
/// `external` robots are driven from outside and placed nowhere.
pub fn plan(
    endpoints: &[String],
    places: &[String],
    n: usize,
    external: &[u32],
) -> Result<Vec<HostPlan>, PlacementError> {
    if endpoints.is_empty() {
        return if places.is_empty() {
            Ok(Vec::new())
        } else {
            Err(PlacementError::NoHosts)
        };
    }
    let mut hosts: Vec<HostPlan> = endpoints
        .iter()
        .enumerate()
        .map(|(i, e)| {
            check_endpoint(e)?;
            Ok(HostPlan {
                name: format!("host{}", i + 1),
                endpoint: e.clone(),
                robots: Vec::new(),
            })
        })
        .collect::<Result<_, _>>()?;
    let mut taken: BTreeMap<u32, usize> = external.iter().map(|&r| (r, usize::MAX)).collect();
    if places.is_empty() {
        let local: Vec<u32> = (0..n as u32).filter(|r| !taken.contains_key(r)).collect();
        for (h, r) in blocks(local.len(), hosts.len() + 1)
            .into_iter()
            .skip(1)
            .enumerate()
        {
            hosts[h].robots = local[r].to_vec();
        }
    } else {
        for spec in places {
            let (name, robots) = parse_place(spec)?;
            let h = hosts.iter().position(|h| h.name == name).ok_or_else(|| {
                PlacementError::UnknownHost {
                    name: name.clone(),
                    known: hosts
                        .iter()
                        .map(|h| h.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", "),
                }
            })?;
            for r in robots {
                if r as usize >= n {
                    return Err(PlacementError::UnknownRobot {
                        robot: r,
                        host: name.clone(),
                        last: n.saturating_sub(1),
                    });
                }
                if taken.insert(r, h).is_some() {
                    return Err(PlacementError::Twice(r));
                }
                hosts[h].robots.push(r);
            }
        }
    }
    for h in &mut hosts {
        h.robots.sort_unstable();
    }
    hosts.retain(|h| !h.robots.is_empty());
    Ok(hosts)
}

#[cfg(test)]
mod tests {
    use super::{PlacementError, blocks, check_endpoint, parse_place, plan};

    fn eps(k: usize) -> Vec<String> {
        (0..k)
            .map(|i| format!("tcp/10.77.0.{}:7447", i + 2))
            .collect()
    }

    #[test]
    fn blocks_differ_by_at_most_one_and_the_smaller_come_first() {
        let b = blocks(10, 3);
        assert_eq!(b, vec![0..3, 3..6, 6..10]);
        assert_eq!(blocks(3, 2), vec![0..1, 1..3]);
        assert_eq!(blocks(1, 3), vec![0..0, 0..0, 0..1]);
    }

    #[test]
    fn the_automatic_split_keeps_the_leader_here() {
        let p = plan(&eps(1), &[], 3, &[]).unwrap();
        assert_eq!(p.len(), 1);
        assert_eq!(
            (p[0].name.as_str(), p[0].robots.clone()),
            ("host1", vec![1, 2])
        );
        let p = plan(&eps(2), &[], 10, &[]).unwrap();
        assert_eq!(p[0].robots, vec![3, 4, 5]);
        assert_eq!(p[1].robots, vec![6, 7, 8, 9]);
        let p = plan(&eps(1), &[], 4, &[3]).unwrap();
        assert_eq!(p[0].robots, vec![1, 2]);
    }

    #[test]
    fn explicit_placement_takes_ranges_and_lists() {
        assert_eq!(
            parse_place("host2=1-3,7"),
            Ok(("host2".into(), vec![1, 2, 3, 7]))
        );
        let p = plan(&eps(2), &["host2=1-2".into(), "host1=4".into()], 5, &[]).unwrap();
        assert_eq!(p[0].robots, vec![4]);
        assert_eq!(p[1].robots, vec![1, 2]);
        // host2 alone: host1 gets nothing and is left out.
        let p = plan(&eps(2), &["host2=1".into()], 3, &[]).unwrap();
        assert_eq!((p.len(), p[0].name.as_str()), (1, "host2"));
    }

    #[test]
    fn bad_placements_are_refused() {
        let e = eps(1);
        assert!(matches!(
            parse_place("host1"),
            Err(PlacementError::Syntax(_))
        ));
        assert!(matches!(
            parse_place("host1=3-1"),
            Err(PlacementError::Robots { .. })
        ));
        assert!(matches!(
            parse_place("host1=x"),
            Err(PlacementError::Robots { .. })
        ));
        assert!(matches!(
            plan(&e, &["host9=1".into()], 3, &[]),
            Err(PlacementError::UnknownHost { .. })
        ));
        assert!(matches!(
            plan(&e, &["host1=3".into()], 3, &[]),
            Err(PlacementError::UnknownRobot { robot: 3, .. })
        ));
        assert_eq!(
            plan(&e, &["host1=1,1".into()], 3, &[]),
            Err(PlacementError::Twice(1))
        );
        assert_eq!(
            plan(&e, &["host1=1".into()], 3, &[1]),
            Err(PlacementError::Twice(1))
        );
        assert_eq!(
            plan(&[], &["host1=1".into()], 3, &[]),
            Err(PlacementError::NoHosts)
        );
    }

    #[test]
    fn endpoints_are_tcp_with_a_port() {
        assert!(check_endpoint("tcp/10.77.0.2:7447").is_ok());
        assert!(check_endpoint("tcp/[::1]:7447").is_ok());
        assert!(check_endpoint("tcp/host.example:7447").is_ok());
        assert!(check_endpoint("udp/10.0.0.1:7447").is_err());
        assert!(check_endpoint("tcp/10.0.0.1").is_err());
        assert!(check_endpoint("tcp/:7447").is_err());
        assert!(check_endpoint("10.0.0.1:7447").is_err());
    }
}
