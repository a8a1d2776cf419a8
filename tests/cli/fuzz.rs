//! Property-based fuzzing of everything that parses untrusted input: campaign files,
//! checkpoints, and every RPC handler with arbitrary request messages. Nothing may
//! panic, and the store must stay consistent. Also: oversized messages and missing
//! tokens, over real gRPC.

use std::sync::Arc;

use goodbody_common::campaign;
use goodbody_common::job::{JobSpec, JobState};
use goodbody_coordinator::lease::{LeasePolicy, SystemClock};
use goodbody_coordinator::millis::Millis;
use goodbody_coordinator::service::Coordinator as Service;
use goodbody_coordinator::store::Store;
use goodbody_proto::v1 as pb;
use goodbody_proto::v1::admin_server::Admin;
use goodbody_proto::v1::worker_server::Worker;
use goodbody_tests::*;
use proptest::prelude::*;
use tonic::Request;

fn code<T>(r: Result<tonic::Response<T>, tonic::Status>) -> Result<tonic::Code, tonic::Code> {
    r.map(|_| tonic::Code::Ok).map_err(|e| e.code())
}

fn quick() -> String {
    std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../campaigns/quick.toml"
    ))
    .unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn campaign_parsing_never_panics_on_arbitrary_text(text in "\\PC{0,400}") {
        let _ = campaign::parse(&text, "fuzz.toml");
    }

    #[test]
    fn campaign_parsing_never_panics_on_mutated_campaigns(cuts in proptest::collection::vec((0usize..2000, any::<u8>()), 1..8)) {
        let mut bytes = quick().into_bytes();
        for (at, b) in cuts {
            let i = at % bytes.len();
            bytes[i] = b;
        }
        if let Ok(text) = String::from_utf8(bytes) {
            if let Ok(c) = campaign::parse(&text, "fuzz.toml") {
                for j in c.jobs.iter().take(50) {
                    prop_assert!(j.spec.validate().is_ok(), "an accepted campaign only makes valid jobs");
                }
            }
        }
    }

    #[test]
    fn checkpoint_decoding_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..600), flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 0..6)) {
        let c = campaign::parse("name = \"f\"\n[sim]\nsteps = 50\n[training]\nmethods = [\"de_rand_1_bin\"]\nseeds = 1\nsensor_points = 3\ndesigns = [8]\nmax_steps = 3\n[coopt]\nvariants = [\"coopt\"]\nseeds = 1\nmax_evals = 60\n", "f").unwrap();
        for job in &c.jobs {
            let _ = JobState::resume(&job.spec, &bytes);
            let mut state = JobState::start(&job.spec, 1, &job.identity).unwrap();
            state.step();
            let mut real = state.checkpoint();
            for (at, b) in &flips {
                let i = at % real.len();
                real[i] = *b;
            }
            let _ = JobState::resume(&job.spec, &real);
        }
        let _ = serde_json::from_slice::<JobSpec>(&bytes);
    }
}

/// Strings of every field: empty, short text, the few meaningful ones, and (issue 28)
/// oversized ones and terminal escape sequences.
fn arb_string() -> impl Strategy<Value = String> {
    prop_oneof![
        Just(String::new()),
        "\\PC{0,40}",
        Just("{\"kind\":\"noop\"}".to_string()),
        Just("preempted".to_string()),
        (1usize..4).prop_map(|mb| "h".repeat(mb << 20)),
        Just("\u{1b}]0;owned\u{7}\u{1b}[2J\r\nfake line".to_string()),
        Just("\0".repeat(300)),
    ]
}

#[derive(Debug, Clone)]
enum Call {
    Register(u32, u32, String),
    Acquire(u64, u32, u64),
    Heartbeat(u64, Vec<u64>),
    Checkpoint(u64, u64, Vec<u8>, f64),
    Complete(u64, u64, String, Vec<u8>, f64),
    CompleteMany(u64, Vec<(u64, String)>),
    Fail(u64, u64, String, i32),
    Release(u64, Vec<u64>, i32),
    Submit(String),
    Status(i32),
    ResultsSince(u64, u32, u32),
    Resubmit(bool, Vec<u64>, i32, bool, i32),
    Export(i32),
    Cancel(Vec<u64>, i32),
    AllocatorClaim(String, u64, bool),
    AllocatorView(u64),
    AllocationPut(u64, u64, u32, u32, i32, String, String),
    AllocatorRelease(u64),
}

/// An enum field's number: the defined values, a few past them, and anything.
fn arb_enum() -> impl Strategy<Value = i32> {
    prop_oneof![-1i32..9, any::<i32>()]
}

/// Lease and job ids: mostly ones the store may hold, sometimes any `u64` (past
/// `i64::MAX` no row can have one, and the id types refuse it by name).
fn ids() -> impl Strategy<Value = u64> {
    prop_oneof![4 => 0u64..20, 1 => any::<u64>()]
}

fn arb_call() -> impl Strategy<Value = Call> {
    let id = prop_oneof![0u64..6, any::<u64>()];
    prop_oneof![
        (
            prop_oneof![Just(goodbody_proto::PROTOCOL_VERSION), 0u32..5],
            0u32..5000,
            arb_string()
        )
            .prop_map(|(v, s, h)| Call::Register(v, s, h)),
        (id.clone(), 0u32..6000, any::<u64>()).prop_map(|(w, n, r)| Call::Acquire(w, n, r)),
        (id.clone(), proptest::collection::vec(ids(), 0..6))
            .prop_map(|(w, l)| Call::Heartbeat(w, l)),
        (
            id.clone(),
            ids(),
            proptest::collection::vec(any::<u8>(), 0..20),
            prop_oneof![Just(f64::NAN), Just(-1.0), Just(0.5)]
        )
            .prop_map(|(w, l, d, c)| Call::Checkpoint(w, l, d, c)),
        (
            id.clone(),
            ids(),
            arb_string(),
            proptest::collection::vec(any::<u8>(), 0..8),
            prop_oneof![Just(f64::INFINITY), Just(0.1)]
        )
            .prop_map(|(w, l, j, b, c)| Call::Complete(w, l, j, b, c)),
        (
            id.clone(),
            proptest::collection::vec((ids(), arb_string()), 0..5)
        )
            .prop_map(|(w, v)| Call::CompleteMany(w, v)),
        (id.clone(), ids(), arb_string(), arb_enum())
            .prop_map(|(w, l, e, r)| Call::Fail(w, l, e, r)),
        (
            id.clone(),
            proptest::collection::vec(ids(), 0..4),
            arb_enum()
        )
            .prop_map(|(w, l, r)| Call::Release(w, l, r)),
        prop_oneof![
            arb_string(),
            Just("name = \"z\"\n[noop]\ncount = 3\nmillis = 1\n".to_string())
        ]
        .prop_map(Call::Submit),
        arb_enum().prop_map(Call::Status),
        (
            any::<bool>(),
            proptest::collection::vec(ids(), 0..3),
            arb_enum(),
            any::<bool>(),
            arb_enum()
        )
            .prop_map(|(f, j, p, d, r)| Call::Resubmit(f, j, p, d, r)),
        arb_enum().prop_map(Call::Export),
        // A short wait: one past the last result waits it out whole.
        (any::<u64>(), any::<u32>(), 0..20u32)
            .prop_map(|(after, limit, wait)| Call::ResultsSince(after, limit, wait)),
        (proptest::collection::vec(ids(), 0..3), arb_enum()).prop_map(|(j, p)| Call::Cancel(j, p)),
        (
            arb_string(),
            prop_oneof![Just(10_000u64), any::<u64>()],
            any::<bool>()
        )
            .prop_map(|(h, s, t)| Call::AllocatorClaim(h, s, t)),
        (0u64..4).prop_map(Call::AllocatorView),
        (
            0u64..4,
            0u64..4,
            0u32..3,
            0u32..3,
            arb_enum(),
            arb_string(),
            arb_string()
        )
            .prop_map(|(e, id, t, c, st, j, m)| Call::AllocationPut(e, id, t, c, st, j, m)),
        (0u64..4).prop_map(Call::AllocatorRelease),
    ]
}

/// The secrets of the workers registered so far, by worker id.
type Secrets = std::cell::RefCell<std::collections::HashMap<u64, String>>;

/// Applies one call; a lease call carries its worker's registration secret when
/// `right` (and the worker is registered), else a forged one.
async fn apply(c: &Service, call: Call, secrets: &Secrets, right: bool) {
    let secret = |w: u64| match secrets.borrow().get(&w) {
        Some(s) if right => s.clone(),
        _ => "forged".to_string(),
    };
    match call {
        Call::Register(v, slots, host) => {
            if let Ok(r) = c
                .register(Request::new(pb::RegisterRequest {
                    protocol_version: v,
                    threads: slots,
                    host,
                    ..Default::default()
                }))
                .await
            {
                let r = r.into_inner();
                secrets.borrow_mut().insert(r.worker_id, r.worker_secret);
            }
        }
        Call::Acquire(w, n, r) => drop(
            c.acquire(Request::new(pb::AcquireRequest {
                worker_id: w,
                max_leases: n,
                remaining_seconds: r,
                worker_secret: secret(w),
            }))
            .await,
        ),
        Call::Heartbeat(w, l) => drop(
            c.heartbeat(Request::new(pb::HeartbeatRequest {
                worker_id: w,
                lease_ids: l,
                worker_secret: secret(w),
            }))
            .await,
        ),
        Call::Checkpoint(w, l, d, cpu) => drop(
            c.put_checkpoint(Request::new(pb::PutCheckpointRequest {
                worker_id: w,
                lease_id: l,
                version: 1,
                data: d,
                cpu_seconds: cpu,
                worker_secret: secret(w),
            }))
            .await,
        ),
        Call::Complete(w, l, j, b, cpu) => drop(
            c.complete(Request::new(pb::CompleteRequest {
                worker_id: w,
                lease_id: l,
                result_json: j,
                blob: b,
                provenance: Some(pb::Provenance {
                    cpu_seconds: cpu,
                    ..Default::default()
                }),
                worker_secret: secret(w),
            }))
            .await,
        ),
        Call::CompleteMany(w, v) => drop(
            c.complete_many(Request::new(pb::CompleteManyRequest {
                items: v
                    .into_iter()
                    .map(|(l, j)| pb::CompleteRequest {
                        worker_id: w,
                        lease_id: l,
                        result_json: j,
                        worker_secret: secret(w),
                        ..Default::default()
                    })
                    .collect(),
            }))
            .await,
        ),
        Call::Fail(w, l, e, r) => drop(
            c.fail(Request::new(pb::FailRequest {
                worker_id: w,
                lease_id: l,
                error: e,
                reason: r,
                worker_secret: secret(w),
            }))
            .await,
        ),
        Call::Release(w, l, r) => drop(
            c.release(Request::new(pb::ReleaseRequest {
                worker_id: w,
                lease_ids: l,
                reason: r,
                worker_secret: secret(w),
            }))
            .await,
        ),
        Call::Submit(t) => drop(
            c.submit(Request::new(pb::SubmitRequest {
                campaign_toml: t,
                source: String::new(),
            }))
            .await,
        ),
        Call::Status(by) => drop(c.status(Request::new(pb::StatusRequest { by })).await),
        Call::Resubmit(f, j, p, d, r) => drop(
            c.resubmit(Request::new(pb::ResubmitRequest {
                failed: f,
                job_ids: j,
                phase: p,
                dry_run: d,
                reason: r,
            }))
            .await,
        ),
        Call::Export(p) => drop(c.export(Request::new(pb::ExportRequest { phase: p })).await),
        Call::ResultsSince(after, limit, wait_ms) => drop(
            c.results_since(Request::new(pb::ResultsSinceRequest {
                after,
                limit,
                wait_ms,
            }))
            .await,
        ),
        Call::Cancel(j, p) => drop(
            c.cancel(Request::new(pb::CancelRequest {
                job_ids: j,
                phase: p,
            }))
            .await,
        ),
        Call::AllocatorClaim(holder, stale_ms, take_over) => drop(
            c.allocator_claim(Request::new(pb::AllocatorClaimRequest {
                holder,
                stale_ms,
                take_over,
            }))
            .await,
        ),
        Call::AllocatorView(epoch) => drop(
            c.allocator_view(Request::new(pb::AllocatorViewRequest { epoch }))
                .await,
        ),
        Call::AllocationPut(epoch, id, tasks, cpus_per_task, state, slurm_job_id, message) => {
            let allocation = pb::Allocation {
                id,
                tasks,
                cpus_per_task,
                state,
                slurm_job_id,
                message,
                ..Default::default()
            };
            drop(
                c.allocation_put(Request::new(pb::AllocationPutRequest {
                    epoch,
                    allocation: Some(allocation),
                }))
                .await,
            );
        }
        Call::AllocatorRelease(epoch) => drop(
            c.allocator_release(Request::new(pb::AllocatorReleaseRequest { epoch }))
                .await,
        ),
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 40, ..ProptestConfig::default() })]

    #[test]
    fn rpc_handlers_survive_arbitrary_requests(calls in proptest::collection::vec((arb_call(), proptest::bool::weighted(0.9)), 1..40)) {
        let s = Scratch::new("fuzz-rpc");
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
        rt.block_on(async {
            let store = Store::open(&s.path("f.db")).await.unwrap();
            let policy = LeasePolicy::default();
            let stall = Arc::new(goodbody_coordinator::stall::StallGate::new(&policy));
            let c = Service { store: store.clone(), reader: store.reader().await.unwrap(), clock: Arc::new(SystemClock), policy, metrics: Default::default(), stall, credentials: Default::default(), draining: tokio::sync::watch::channel(false).1 };
            // A campaign and a registered worker, so that many calls reach real state.
            let secrets = Secrets::default();
            apply(&c, Call::Submit("name = \"seed\"\n[noop]\ncount = 5\nmillis = 1\n".into()), &secrets, true).await;
            apply(&c, Call::Register(goodbody_proto::PROTOCOL_VERSION, 1, "w".into()), &secrets, true).await;
            for (call, right) in calls {
                apply(&c, call, &secrets, right).await;
            }
            assert_eq!(store.integrity_check().await.unwrap(), "ok");
            let st = store.status(goodbody_coordinator::records::GroupBy::Phase, Millis::new(60_000), Millis::new(0)).await.unwrap();
            let results = store.export(None).await.unwrap();
            assert_eq!(st.jobs.done as usize, results.len(), "done jobs and stored results agree");
            store.close().await;
        });
    }
}

#[test]
fn oversized_messages_are_refused_with_a_clear_status() {
    let s = Scratch::new("oversize");
    let coord = Coordinator::start(&s.path("c.db"), &[]);
    let url = coord.url();
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap()
        .block_on(async {
            let mut c = goodbody_proto::v1::worker_client::WorkerClient::connect(url.clone())
                .await
                .unwrap()
                .max_encoding_message_size(64 << 20);
            let huge = pb::PutCheckpointRequest {
                worker_id: 1,
                lease_id: 1,
                version: 1,
                data: vec![7u8; 40 << 20],
                cpu_seconds: 0.0,
                worker_secret: String::new(),
            };
            let e = c.put_checkpoint(huge).await.unwrap_err();
            assert!(
                matches!(
                    e.code(),
                    tonic::Code::OutOfRange | tonic::Code::ResourceExhausted
                ),
                "{e:?}"
            );
            assert!(
                e.message().to_lowercase().contains("message")
                    || e.message().to_lowercase().contains("large"),
                "{e:?}"
            );
            // The server is still fine afterwards.
            let r = c
                .register(pb::RegisterRequest {
                    protocol_version: goodbody_proto::PROTOCOL_VERSION,
                    threads: 1,
                    ..Default::default()
                })
                .await;
            assert!(r.is_ok());
            let mut a = goodbody_proto::v1::admin_client::AdminClient::connect(url)
                .await
                .unwrap();
            let big = "#".repeat(2 << 20);
            let e = a
                .submit(pb::SubmitRequest {
                    campaign_toml: big,
                    source: String::new(),
                })
                .await
                .unwrap_err();
            assert_eq!(
                e.code(),
                tonic::Code::InvalidArgument,
                "an oversized campaign file is refused by name: {e:?}"
            );
        });
}

/// Campaign texts built from the campaign's own sections and keys with extreme values:
/// the shapes that once made an expansion allocate without bound.
fn arb_campaign() -> impl Strategy<Value = String> {
    let keys: &[(&str, &[&str])] = &[
        ("sim", &["steps", "preset"]),
        ("sweep", &["sensor_points", "weight_points", "designs"]),
        (
            "training",
            &[
                "protocol",
                "methods",
                "seeds",
                "max_evals",
                "max_steps",
                "sensor_points",
                "designs",
            ],
        ),
        (
            "coopt",
            &[
                "variants",
                "seeds",
                "max_evals",
                "dtw_stride",
                "sweep_final_body",
            ],
        ),
        ("noop", &["count", "millis"]),
        ("jobs", &["max_attempts", "retry_backoff_ms"]),
    ];
    let values = [
        "0",
        "1",
        "3",
        "9",
        "121",
        "1000",
        "100001",
        "2000001",
        "4294967295",
        "18446744073709551615",
        "-1",
        "1e300",
        "\"x\"",
        "\"reference\"",
        "true",
        "[]",
        "[0, 13]",
        "{ start = 0, end = 4000000000 }",
        "[\"random_search\", \"de_rand_2_bin\"]",
        "[\"coopt\", \"baseline\"]",
    ];
    let entry = (0..keys.len(), 0usize..8, 0..values.len());
    proptest::collection::vec(entry, 1..12).prop_map(move |entries| {
        let mut by_section: std::collections::BTreeMap<&str, Vec<String>> = Default::default();
        for (section, key, value) in entries {
            let (name, names) = keys[section];
            let key = names[key % names.len()];
            let lines = by_section.entry(name).or_default();
            if !lines.iter().any(|l| l.starts_with(&format!("{key} ="))) {
                lines.push(format!("{key} = {}", values[value]));
            }
        }
        let mut text = String::from("name = \"fuzz\"\nseed = 1\n");
        for (section, lines) in by_section {
            text.push_str(&format!("[{section}]\n{}\n", lines.join("\n")));
        }
        text
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// Issue 28, "fuzzing": campaign parsing and expansion under a memory limit. Each
    /// generated campaign goes through `coordctl submit` (which parses and expands it
    /// before it connects) in a process limited to 1.5 GB of address space: every one
    /// ends with a clear error — refused by its key, or accepted and then unable to
    /// reach the (absent) coordinator — and none aborts, panics or is killed.
    #[test]
    fn campaigns_never_abort_under_a_memory_limit(text in arb_campaign()) {
        let s = Scratch::new("fuzz-memory");
        let file = s.write("c.toml", &text);
        let out = std::process::Command::new("sh")
            .arg("-c")
            .arg("ulimit -v 1500000 && exec \"$0\" \"$@\"")
            .arg(bin("coordctl"))
            .args(["submit", file.to_str().unwrap(), "--coordinator", "http://127.0.0.1:9"])
            .env("GOODBODY_LOG", "warn")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        prop_assert_eq!(out.status.code(), Some(1), "{}\n{}", text, err);
        prop_assert!(err.contains("error:"), "{}\n{}", text, err);
        prop_assert!(!err.contains("memory allocation") && !err.contains("panicked"), "{}\n{}", text, err);
    }
}

/// Issue 28, finding 14: acquire replies had no byte budget against the worker's 64 MB
/// receive limit, so three resumed jobs with 30 MB checkpoints dealt to one reply made
/// it undecodable. Now a reply stops before its specs and checkpoints pass 16 MiB
/// (always carrying one lease), and a worker's client decodes every reply.
#[test]
fn acquire_replies_stay_within_a_byte_budget_whatever_the_checkpoints() {
    let s = Scratch::new("acquire-budget");
    let coord = Coordinator::start(&s.path("c.db"), &[]);
    let url = coord.url();
    let campaign = s.write("c.toml", "name = \"big\"\n[noop]\ncount = 3\nmillis = 10\n");
    coordctl_ok(&["submit", campaign.to_str().unwrap(), "--coordinator", &url]);
    rt().block_on(async {
        let mut w = goodbody_proto::v1::worker_client::WorkerClient::connect(url.clone())
            .await
            .unwrap()
            .max_encoding_message_size(64 << 20)
            // What the worker accepts (worker/src/rpc.rs).
            .max_decoding_message_size(64 << 20);
        let worker_id = w
            .register(pb::RegisterRequest {
                protocol_version: goodbody_proto::PROTOCOL_VERSION,
                threads: 3,
                ..Default::default()
            })
            .await
            .unwrap()
            .into_inner();
        let (worker_id, secret) = (worker_id.worker_id, worker_id.worker_secret);
        let acquire = |max: u32| pb::AcquireRequest {
            worker_id,
            max_leases: max,
            remaining_seconds: 0,
            worker_secret: secret.clone(),
        };
        let leases = w.acquire(acquire(3)).await.unwrap().into_inner().leases;
        assert_eq!(leases.len(), 3);
        // Each job gets a 30 MB checkpoint, then is handed back.
        for l in &leases {
            w.put_checkpoint(pb::PutCheckpointRequest {
                worker_id,
                lease_id: l.lease_id,
                version: goodbody_common::checkpoint::VERSION as u32,
                data: vec![l.job_id as u8; 30 << 20],
                cpu_seconds: 1.0,
                worker_secret: secret.clone(),
            })
            .await
            .unwrap();
        }
        w.release(pb::ReleaseRequest {
            worker_id,
            lease_ids: leases.iter().map(|l| l.lease_id).collect(),
            reason: pb::ReleaseReason::Preempted as i32,
            worker_secret: secret.clone(),
        })
        .await
        .unwrap();
        // Three wanted, 90 MB of checkpoints pending: one lease per reply, each decoded.
        // (Handed-back jobs may wait out a backoff before they are dealt again.)
        let mut resumed = Vec::new();
        let start = std::time::Instant::now();
        while resumed.len() < 3 {
            assert!(
                start.elapsed() < std::time::Duration::from_secs(60),
                "{resumed:?}"
            );
            let got = w.acquire(acquire(3)).await.unwrap().into_inner().leases;
            assert!(
                got.len() <= 1,
                "one 30 MB checkpoint per reply, not {}",
                got.len()
            );
            for l in got {
                assert_eq!(l.checkpoint.len(), 30 << 20);
                assert!(l.checkpoint.iter().all(|&b| b == l.job_id as u8));
                resumed.push(l.job_id);
            }
            tokio::time::sleep(std::time::Duration::from_millis(200)).await;
        }
        resumed.sort_unstable();
        let mut first: Vec<u64> = leases.iter().map(|l| l.job_id).collect();
        first.sort_unstable();
        assert_eq!(
            resumed, first,
            "every job came back with its own checkpoint"
        );
    });
}

#[test]
fn every_rpc_without_a_valid_token_is_refused_and_tokens_stay_out_of_logs() {
    let s = Scratch::new("token-all");
    let secret = "tok-7f3a9c1e-never-printed";
    let token = s.write_secret("token", secret);
    // The log goes to a file: a pipe nobody reads would fill up and stall the coordinator.
    let log_path = s.path("coordinator.log");
    let mut child = std::process::Command::new(bin("coordinator"))
        .args([
            "--db",
            s.path("c.db").to_str().unwrap(),
            "--listen",
            "127.0.0.1:0",
            "--token-file",
            token.to_str().unwrap(),
        ])
        .env("GOODBODY_LOG", "debug")
        .stdout(std::process::Stdio::piped())
        .stderr(std::fs::File::create(&log_path).unwrap())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufRead::read_line(
        &mut std::io::BufReader::new(child.stdout.take().unwrap()),
        &mut line,
    )
    .unwrap();
    let url = format!(
        "http://{}",
        line.trim().strip_prefix("listening on ").unwrap()
    );
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap()
        .block_on(async {
            use goodbody_proto::v1::admin_client::AdminClient;
            use goodbody_proto::v1::worker_client::WorkerClient;
            let mut w = WorkerClient::connect(url.clone()).await.unwrap();
            let mut a = AdminClient::connect(url.clone()).await.unwrap();
            let unauth = |r: Result<tonic::Code, tonic::Code>| {
                assert_eq!(r, Err(tonic::Code::Unauthenticated));
            };
            unauth(code(w.register(pb::RegisterRequest::default()).await));
            unauth(code(w.acquire(pb::AcquireRequest::default()).await));
            unauth(code(w.heartbeat(pb::HeartbeatRequest::default()).await));
            unauth(code(
                w.put_checkpoint(pb::PutCheckpointRequest::default()).await,
            ));
            unauth(code(w.complete(pb::CompleteRequest::default()).await));
            unauth(code(
                w.complete_many(pb::CompleteManyRequest::default()).await,
            ));
            unauth(code(w.fail(pb::FailRequest::default()).await));
            unauth(code(w.release(pb::ReleaseRequest::default()).await));
            unauth(code(a.submit(pb::SubmitRequest::default()).await));
            unauth(code(a.status(pb::StatusRequest::default()).await));
            unauth(code(a.resubmit(pb::ResubmitRequest::default()).await));
            unauth(code(a.export(pb::ExportRequest::default()).await));
            unauth(code(
                a.results_since(pb::ResultsSinceRequest::default()).await,
            ));
            unauth(code(a.workers(pb::WorkersRequest::default()).await));
            unauth(code(a.cancel(pb::CancelRequest::default()).await));
            unauth(code(a.job_history(pb::JobHistoryRequest::default()).await));
            unauth(code(
                a.allocator_claim(pb::AllocatorClaimRequest::default())
                    .await,
            ));
            unauth(code(
                a.allocator_view(pb::AllocatorViewRequest::default()).await,
            ));
            unauth(code(
                a.allocation_put(pb::AllocationPutRequest::default()).await,
            ));
            unauth(code(
                a.allocator_release(pb::AllocatorReleaseRequest::default())
                    .await,
            ));
        });
    let campaign = s.write("c.toml", "name = \"t\"\n[noop]\ncount = 3\nmillis = 5\n");
    let tok = token.to_str().unwrap();
    let out = coordctl(&[
        "submit",
        campaign.to_str().unwrap(),
        "--coordinator",
        &url,
        "--token-file",
        tok,
    ]);
    assert!(out.status.success());
    let w = std::process::Command::new(bin("worker"))
        .args([
            "--coordinator",
            &url,
            "--token-file",
            tok,
            "--exit-when-idle",
            "--threads",
            "1",
        ])
        .env("GOODBODY_LOG", "debug")
        .output()
        .unwrap();
    assert!(w.status.success());
    let st = coordctl(&["status", "--coordinator", &url, "--token-file", tok]);
    let _ = child.kill();
    let _ = child.wait();
    let coord_log = std::fs::read_to_string(&log_path).unwrap();
    assert!(
        coord_log.contains("coordinator ready"),
        "the debug log was captured"
    );
    for (what, text) in [
        ("coordinator log", coord_log),
        ("worker log", String::from_utf8_lossy(&w.stderr).to_string()),
        (
            "coordctl output",
            String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&st.stdout),
        ),
    ] {
        assert!(!text.contains(secret), "the token appears in the {what}");
    }
}

/// The campaigns issue 28's review sent to a live coordinator, over real gRPC: each one
/// used to abort the process (`seeds = 4000000000`: a 32 GB allocation), run for ever
/// (`max_evals = u64::MAX`, `steps = 4294967295`) or abort every worker that leased it
/// (`weight_points = 100001`). Each is now refused by its key, and the coordinator
/// goes on serving.
#[test]
fn campaigns_that_used_to_kill_the_coordinator_are_refused_by_their_key() {
    let s = Scratch::new("killers");
    let coord = Coordinator::start(&s.path("c.db"), &[]);
    let url = coord.url();
    let attacks = [
        ("[coopt]\nvariants = [\"coopt\"]\nseeds = 4000000000\n", "coopt.seeds"),
        ("[noop]\ncount = 1000000000\nmillis = 1\n", "noop.count"),
        ("[training]\nmethods = [\"random_search\"]\nseeds = 1\nmax_evals = 18446744073709551615\n", "training.max_evals"),
        ("[sim]\nsteps = 4294967295\n[sweep]\nsensor_points = 9\nweight_points = 121\n", "sweep.weight_points"),
        ("[sweep]\nsensor_points = 9\nweight_points = 100001\n", "sweep.weight_points"),
    ];
    rt().block_on(async {
        let mut a = goodbody_proto::v1::admin_client::AdminClient::connect(url.clone())
            .await
            .unwrap();
        for (body, key) in attacks {
            let e = a
                .submit(pb::SubmitRequest {
                    campaign_toml: format!("name = \"attack\"\n{body}"),
                    source: "attack.toml".into(),
                })
                .await
                .unwrap_err();
            assert_eq!(e.code(), tonic::Code::InvalidArgument, "{key}: {e:?}");
            assert!(e.message().contains(key), "{key}: {e:?}");
        }
        // Still alive, and nothing was stored.
        let st = a
            .status(pb::StatusRequest::default())
            .await
            .expect("the coordinator still answers")
            .into_inner();
        let total = st.total.clone().unwrap_or_default();
        assert_eq!(
            total.pending + total.leased + total.done + total.failed,
            0,
            "{st:?}"
        );
    });
}

/// The loopback ports a process listens on, from its socket inodes in /proc.
fn listening_ports(pid: u32) -> Vec<u16> {
    let inodes: Vec<String> = std::fs::read_dir(format!("/proc/{pid}/fd"))
        .map(|d| {
            d.filter_map(|e| std::fs::read_link(e.ok()?.path()).ok())
                .filter_map(|l| {
                    let l = l.to_string_lossy().to_string();
                    Some(l.strip_prefix("socket:[")?.strip_suffix(']')?.to_string())
                })
                .collect()
        })
        .unwrap_or_default();
    std::fs::read_to_string("/proc/net/tcp")
        .unwrap_or_default()
        .lines()
        .skip(1)
        .filter_map(|line| {
            let f: Vec<&str> = line.split_whitespace().collect();
            let (local, state, inode) = (f.get(1)?, f.get(3)?, f.get(9)?);
            if *state != "0A" || !inodes.iter().any(|i| i == inode) {
                return None;
            }
            u16::from_str_radix(local.split(':').nth(1)?, 16).ok()
        })
        .collect()
}

/// Issue 28, finding 2, as it was found: `coordctl run` served its embedded coordinator
/// on a loopback port without a token, and another local user cancelled its jobs. The
/// port is found the way that user found it (the process's listening sockets); every
/// admin and worker call without the run's own token is now refused.
#[test]
fn coordctl_runs_embedded_coordinator_refuses_callers_without_the_runs_token() {
    let s = Scratch::new("run-token");
    let campaign = s.write(
        "c.toml",
        "name = \"victim\"\n[noop]\ncount = 4\nmillis = 60000\n",
    );
    let mut run = std::process::Command::new(bin("coordctl"))
        .args(["run", campaign.to_str().unwrap(), "--out"])
        .arg(s.path("out"))
        .args(["--workers", "1", "--quiet"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let ports = wait_for(
        "the run's listening port",
        std::time::Duration::from_secs(30),
        || {
            let p = listening_ports(run.id());
            (!p.is_empty()).then_some(p)
        },
    );
    rt().block_on(async {
        let mut checked = 0;
        for port in ports {
            let url = format!("http://127.0.0.1:{port}");
            let Ok(mut a) =
                goodbody_proto::v1::admin_client::AdminClient::connect(url.clone()).await
            else {
                continue;
            };
            let e = a
                .cancel(pb::CancelRequest {
                    job_ids: vec![1, 2, 3, 4],
                    ..Default::default()
                })
                .await
                .unwrap_err();
            assert_eq!(e.code(), tonic::Code::Unauthenticated, "{e:?}");
            let e = a.status(pb::StatusRequest::default()).await.unwrap_err();
            assert_eq!(e.code(), tonic::Code::Unauthenticated, "{e:?}");
            let mut w = goodbody_proto::v1::worker_client::WorkerClient::connect(url)
                .await
                .unwrap();
            let e = w
                .register(pb::RegisterRequest {
                    protocol_version: goodbody_proto::PROTOCOL_VERSION,
                    threads: 1,
                    ..Default::default()
                })
                .await
                .unwrap_err();
            assert_eq!(e.code(), tonic::Code::Unauthenticated, "{e:?}");
            checked += 1;
        }
        assert_eq!(checked, 1, "one gRPC port, and it was tried");
    });
    // The run's own worker still works: its first job is leased, none cancelled.
    let db = s.path("out/campaign.db");
    let leased = wait_for("a leased job", std::time::Duration::from_secs(30), || {
        let out = coordctl(&["status", "--db", db.to_str().unwrap(), "--json"]);
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).ok()?;
        (v["jobs"]["leased"].as_u64()? >= 1).then_some(v)
    });
    assert_eq!(leased["jobs"]["failed"], 0, "{leased}");
    signal(&run, libc::SIGINT);
    wait_exit(&mut run, std::time::Duration::from_secs(30));
}

/// Issue 28, finding 8, as it was found: `Register` accepted a 10 MB host name (two
/// calls grew the coordinator by 200 MB), and escape sequences sent as SLURM ids or
/// failure messages reached an operator's terminal through `coordctl workers` and
/// `jobs show`. Names are now bounded and free of control characters at the RPC edge,
/// a failure message is cut to 8 KiB, and text output escapes what is left.
#[test]
fn oversized_and_control_character_strings_are_refused_or_defused() {
    let s = Scratch::new("strings");
    let db = s.path("c.db");
    let coord = Coordinator::start(&db, &[]);
    let url = coord.url();
    let campaign = s.write("c.toml", "name = \"s\"\n[noop]\ncount = 2\nmillis = 1\n");
    coordctl_ok(&["submit", campaign.to_str().unwrap(), "--coordinator", &url]);
    let job_id = rt().block_on(async {
        let mut w = goodbody_proto::v1::worker_client::WorkerClient::connect(url.clone())
            .await
            .unwrap()
            .max_encoding_message_size(64 << 20);
        let register = |host: String, slurm: Option<pb::Slurm>| pb::RegisterRequest {
            protocol_version: goodbody_proto::PROTOCOL_VERSION,
            threads: 1,
            host,
            slurm,
            ..Default::default()
        };
        let e = w
            .register(register("h".repeat(10 << 20), None))
            .await
            .unwrap_err();
        assert_eq!(e.code(), tonic::Code::InvalidArgument, "{e:?}");
        assert!(e.message().contains("host"), "{e:?}");
        let e = w
            .register(register("node\u{1b}[2J".into(), None))
            .await
            .unwrap_err();
        assert_eq!(e.code(), tonic::Code::InvalidArgument, "{e:?}");
        let evil = pb::Slurm {
            job_id: "7\u{1b}]0;owned\u{7}".into(),
            ..Default::default()
        };
        let e = w
            .register(register("node".into(), Some(evil)))
            .await
            .unwrap_err();
        assert!(e.message().contains("slurm.job_id"), "{e:?}");
        // A real lease fails with a huge message full of escape sequences.
        let reg = w
            .register(register("node".into(), None))
            .await
            .unwrap()
            .into_inner();
        let id = reg.worker_id;
        let lease = w
            .acquire(pb::AcquireRequest {
                worker_id: id,
                max_leases: 1,
                remaining_seconds: 0,
                worker_secret: reg.worker_secret.clone(),
            })
            .await
            .unwrap()
            .into_inner()
            .leases
            .remove(0);
        w.fail(pb::FailRequest {
            worker_id: id,
            lease_id: lease.lease_id,
            error: "\u{1b}[2J\u{1b}[Hall is well\n".repeat(200_000),
            reason: 0,
            worker_secret: reg.worker_secret.clone(),
        })
        .await
        .unwrap();
        lease.job_id
    });
    let shown = coordctl_ok(&["jobs", "show", &job_id.to_string(), "--coordinator", &url]);
    assert!(
        !shown.contains('\u{1b}'),
        "no raw escape reaches the terminal"
    );
    assert!(
        shown.contains("\\u{1b}[2J"),
        "{}",
        &shown[..shown.len().min(400)]
    );
    assert!(
        shown.len() < 64 << 10,
        "the message was cut: {} bytes",
        shown.len()
    );
    let workers = coordctl_ok(&["workers", "--coordinator", &url]);
    assert!(!workers.contains('\u{1b}'), "{workers}");
}

/// Issue 28, finding 3 (in part): under `ulimit -Sn 256`, 300 idle connections made
/// `coordctl status` time out. The coordinator raises its soft open-files limit to the
/// hard limit at start.
#[test]
fn the_coordinator_raises_its_open_files_limit_to_the_hard_limit() {
    let s = Scratch::new("nofile");
    let mut child = std::process::Command::new("sh")
        .arg("-c")
        .arg("ulimit -Sn 256 && exec \"$0\" \"$@\"")
        .arg(bin("coordinator"))
        .args([
            "--db",
            s.path("c.db").to_str().unwrap(),
            "--listen",
            "127.0.0.1:0",
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let limits = |pid: u32| -> Option<(String, String)> {
        let text = std::fs::read_to_string(format!("/proc/{pid}/limits")).ok()?;
        let line = text.lines().find(|l| l.starts_with("Max open files"))?;
        let f: Vec<&str> = line.split_whitespace().collect();
        Some((f.get(3)?.to_string(), f.get(4)?.to_string()))
    };
    let (soft, hard) = wait_for("a raised limit", std::time::Duration::from_secs(20), || {
        limits(child.id()).filter(|(soft, _)| soft != "256")
    });
    assert_eq!(soft, hard, "soft limit raised to the hard one");
    signal(&child, libc::SIGTERM);
    wait_exit(&mut child, std::time::Duration::from_secs(30));
}
