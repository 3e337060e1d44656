//! Golden hashes: the log of every shipped scenario (in-process, its first 2 s simulated, or the
//! whole run for a scenario with events, with link impairments where the scenario has them) must keep its exact bytes, so that no refactor
//! silently changes a published experiment. The table was recorded from log format 2 at the
//! commit that added this test; a change of these hashes must be deliberate and explained.
//!
//! To re-record after a deliberate change: `GOLDEN_PRINT=1 cargo test --release -p orchestrator
//! --test golden -- --nocapture` and paste the printed table.

use orchestrator::record::summary::sha256_hex;
use orchestrator::run::{RunOptions, run_in_process};
use orchestrator::scenario::{Overrides, builtin, resolve};

const GOLDEN: &[(&str, &str)] = &[
    (
        "paper-line",
        "4749fca8c850854f51ce64580e56cc7a8be09922017074e9d895a7f477ba90c7",
    ),
    (
        "paper-triangle",
        "469a98536993cd7e8ea7629603df7087b74e554d5e46a2f69b302110972fcf13",
    ),
    (
        "triangle-h0",
        "727ba0260727e659703ded92503444c1358b4ed3d6dd404ccec1105b7dee3e44",
    ),
    (
        "triangle-lossy",
        "6392f4f045e9a41a222c47a6d8bbdb2b6999e0fef4202e564aa770e747c029f2",
    ),
    (
        "circle-line",
        "d25937e7417aba641325d83944d6415ceda188f79c5afd289591fa9eb006aeac",
    ),
    (
        "circle-triangle",
        "13cfecbe047d757670fc61baafc00794e9195d6f9a6dc8f5ae2a9d8eefe933b1",
    ),
    (
        "chain-10",
        "aea99e71dfc6e10daab8fb9795501823b1de0d4e8aafab62f2d33cdbdb6de770",
    ),
    (
        "chain-10-outage",
        "1db2b4b6b7fef7116348b08bf1610da25822e35854db3a2ab282b8baaee269ae",
    ),
    (
        "chain-10-failure",
        "6809f28aef7cde39e69c97f0eb403675ce92b17fe160e3fd163dd8475653f864",
    ),
    (
        "chain-100",
        "5338074c1a4680350d4f213ee1b2e2b9d2e49b0f42759cd39f09ddf030464675",
    ),
    (
        "figure-eight",
        "392af927ecba3a91c23ccb9a25f22d901dd2670e3975455e9662f08e18291f33",
    ),
    (
        "polyline",
        "484c6c6376106c352877fd16fba0f84ff53443c7ddb9bbf0042e5163f320866d",
    ),
];

fn log_hash(name: &str) -> String {
    // A scenario with events runs its whole duration: its first 2 s hold none of them, and a
    // shortened run would leave them outside (refused).
    let text = builtin().iter().find(|b| b.0 == name).map_or("", |b| b.2);
    let ov = Overrides {
        duration: (!text.contains("[[events]]")).then_some(2.0),
        ..Overrides::default()
    };
    let loaded = resolve(name, &ov).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let opts = RunOptions {
        out: dir.path().join("r"),
        log_every: 1,
        quiet: true,
        plots: false,
        realtime: None,
        view: None,
        priority: "normal",
    };
    run_in_process(&loaded, &opts, &|| false).unwrap();
    sha256_hex(&std::fs::read(opts.out.join("log.bin")).unwrap())
}

#[test]
fn every_shipped_scenario_keeps_its_golden_log_bytes() {
    let got: Vec<(String, String)> = builtin()
        .iter()
        .map(|(name, ..)| ((*name).to_string(), log_hash(name)))
        .collect();
    if std::env::var_os("GOLDEN_PRINT").is_some() {
        for (n, h) in &got {
            println!("    (\"{n}\", \"{h}\"),");
        }
    }
    assert_eq!(got.len(), 12, "every shipped scenario");
    let want: Vec<(String, String)> = GOLDEN
        .iter()
        .map(|(n, h)| ((*n).to_string(), (*h).to_string()))
        .collect();
    assert_eq!(got, want);
}
