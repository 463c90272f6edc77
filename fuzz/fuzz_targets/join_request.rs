//! Fuzzes the learner host's side of the join handshake: a saved allocation as a restarted
//! bridge reloads it, then a sequence of join requests as they come off the network. Nothing
//! may panic, and the allocation must stay sound: actor ids unique across hosts, in
//! `local_actors..max_actors`, host ids 1..=n, and a host that joins again gets its ids back.

#![no_main]

use arbitrary::Unstructured;
use libfuzzer_sys::fuzz_target;
use navfleet_bridge::frame::WIRE_VERSION;
use navfleet_bridge::join::{answer_request, Allocator, JoinRequest};
use navfleet_fuzz::{mode, mostly, mostly_in, mutate, Mode};
use navfleet_protocol::PROTOCOL_VERSION;
use std::collections::{BTreeMap, BTreeSet};

fn sound(a: &Allocator, local: u32, max: u32) {
    let mut ids = BTreeSet::new();
    let mut hosts: Vec<u32> = Vec::new();
    for (_, h, v) in a.hosts() {
        hosts.push(h);
        for &id in v {
            assert!(
                id >= local && id < max,
                "actor id {id} outside {local}..{max}"
            );
            assert!(ids.insert(id), "actor id {id} given twice");
        }
    }
    hosts.sort_unstable();
    assert!(
        hosts.iter().enumerate().all(|(i, &h)| h == i as u32 + 1),
        "{hosts:?}"
    );
}

fn run(u: &mut Unstructured<'_>, raw: Option<&[u8]>) -> arbitrary::Result<()> {
    let local = u.int_in_range(0..=4u32)?;
    let max = u.int_in_range(0..=12u32)?;
    let saved: Vec<u8> = if u.ratio(1, 4)? {
        u.arbitrary()?
    } else {
        Vec::new()
    };
    let mut a = Allocator::from_saved(&saved, local, max, PROTOCOL_VERSION, WIRE_VERSION);
    let local = local.min(max);
    sound(&a, local, max);
    let mut given: BTreeMap<String, (u32, Vec<u32>)> = a
        .hosts()
        .map(|(n, h, v)| (n.to_string(), (h, v.to_vec())))
        .collect();
    let names = ["a", "b", "c", "", "d"];
    let mut requests: Vec<Vec<u8>> = raw.map(|r| vec![r.to_vec()]).unwrap_or_default();
    for _ in 0..u.int_in_range(0..=6u8)? {
        let req = JoinRequest {
            protocol_version: mostly(u, PROTOCOL_VERSION)?,
            wire_version: mostly(u, WIRE_VERSION)?,
            name: if u.ratio(7, 8)? {
                u.choose(&names)?.to_string()
            } else {
                u.arbitrary()?
            },
            actors: mostly_in(u, 0..=4)?,
            synthetic: u.ratio(1, 8)?,
        };
        let mut bytes = serde_json::to_vec(&req).expect("serialises");
        if u.ratio(1, 4)? {
            mutate(u, &mut bytes)?;
        }
        requests.push(bytes);
    }
    let bench = u.arbitrary()?;
    for bytes in requests {
        if let Ok((req, host, ids)) = answer_request(&bytes, bench, &mut a) {
            assert_eq!(ids.len() as u32, req.actors);
            if let Some(before) = given.get(&req.name) {
                assert_eq!(before, &(host, ids.clone()), "a rejoin gets its ids back");
            }
            given.insert(req.name.clone(), (host, ids));
        }
        sound(&a, local, max);
    }
    Ok(())
}

fuzz_target!(|data: &[u8]| {
    match mode(data) {
        // Raw mode: the whole input is one request, against a fresh allocation of 2 local
        // actors out of 8.
        Mode::Raw(bytes) => {
            let mut a = Allocator::new(2, 8, PROTOCOL_VERSION, WIRE_VERSION);
            let _ = answer_request(bytes, false, &mut a);
            sound(&a, 2, 8);
        }
        Mode::Built(mut u) => {
            let _ = run(&mut u, None);
        }
    }
});
