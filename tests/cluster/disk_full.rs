//! A full disk under the database: below `--min-free-mb` the coordinator refuses new
//! campaigns, new leases and results with a clear RESOURCE_EXHAUSTED error, keeps the
//! campaign alive (heartbeats go on: no lease expires), loses nothing it acknowledged,
//! and resumes by itself once space returns — on a real tmpfs the test mounts (root;
//! skipped with a message otherwise). The results equal an undisturbed `coordctl run`.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use goodbody_tests::*;

const CAMPAIGN: &str =
    "name = \"df\"\nseed = 4\n[sim]\nsteps = 1500\n[noop]\ncount = 200\nmillis = 150\n\
                        [sweep]\nsensor_points = 3\nweight_points = 5\ndesigns = [0, 13, 40]\n";

/// A small tmpfs, unmounted when dropped (after everything declared later is dropped).
struct Tmpfs(std::path::PathBuf);

impl Tmpfs {
    fn mount(dir: &Path, mib: u32) -> Self {
        std::fs::create_dir_all(dir).unwrap();
        let st = Command::new("mount")
            .args([
                "-t",
                "tmpfs",
                "-o",
                &format!("size={mib}m"),
                "tmpfs",
                dir.to_str().unwrap(),
            ])
            .status()
            .unwrap();
        assert!(st.success(), "mount tmpfs at {}", dir.display());
        Tmpfs(dir.to_path_buf())
    }

    fn free(&self) -> u64 {
        let out = Command::new("df")
            .args(["-B1", "--output=avail", self.0.to_str().unwrap()])
            .output()
            .unwrap();
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .nth(1)
            .unwrap()
            .trim()
            .parse()
            .unwrap()
    }
}

/// A coordinator on `db` with the free-space floor `min_free_mb`, logging to `log`;
/// SIGKILLed when dropped.
struct Coord(std::process::Child);

impl Coord {
    fn start(db: &Path, log: &Path, min_free_mb: u32) -> (Self, String) {
        let mut child = Command::new(bin("coordinator"))
            .args([
                "--db",
                db.to_str().unwrap(),
                "--listen",
                "127.0.0.1:0",
                "--lease-ttl",
                "3s",
                "--min-free-mb",
                &min_free_mb.to_string(),
            ])
            .env("GOODBODY_LOG", "info,goodbody::history=debug")
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(log).unwrap())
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
        (Coord(child), url)
    }
}

impl Drop for Coord {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.0).status();
    }
}

fn root() -> bool {
    // SAFETY: geteuid has no preconditions.
    let root = unsafe { libc::geteuid() } == 0;
    if !root {
        eprintln!("disk-full test skipped: mounting a tmpfs needs root");
    }
    root
}

#[test]
fn a_full_disk_refuses_new_work_loses_nothing_and_resumes_when_space_returns() {
    if !root() {
        return;
    }
    let s = Scratch::new("disk-full");
    let disk = Tmpfs::mount(&s.path("disk"), 48);
    let db = disk.0.join("c.db");
    let log = s.path("coordinator.log");
    let (coord, url) = Coord::start(&db, &log, 16);
    let campaign = s.write("df.toml", CAMPAIGN);
    coordctl_ok(&["submit", campaign.to_str().unwrap(), "--coordinator", &url]);
    let logs: Vec<_> = (0..3).map(|k| s.path(&format!("worker{k}.log"))).collect();
    let mut workers: Vec<_> = logs
        .iter()
        .map(|log| worker_logged(&url, &["--exit-when-idle"], log))
        .collect();
    let done = || status(&url)["jobs"]["done"].as_u64().unwrap();
    wait_for("the first results", Duration::from_secs(60), || {
        (done() >= 20).then_some(())
    });
    // Fill the disk to 8 MiB free (the floor is 16 MiB).
    let filler = disk.0.join("filler");
    let fill = disk.free().saturating_sub(8 << 20);
    std::fs::write(&filler, vec![0u8; fill as usize]).unwrap();
    let other = s.write(
        "other.toml",
        "name = \"other\"\n[noop]\ncount = 5\nmillis = 1\n",
    );
    wait_for(
        "the coordinator to see the disk nearly full",
        Duration::from_secs(10),
        || {
            std::fs::read_to_string(&log)
                .unwrap_or_default()
                .contains("nearly full")
                .then_some(())
        },
    );
    let out = coordctl(&["submit", other.to_str().unwrap(), "--coordinator", &url]);
    assert!(
        !out.status.success(),
        "a new campaign is refused on a full disk"
    );
    let refused = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(
        refused.contains("MiB free") && refused.contains("ResourceExhausted"),
        "a clear refusal: {refused}"
    );
    // Nothing is stored while the disk is full, and no healthy lease expires (3 s TTL).
    std::thread::sleep(Duration::from_millis(500));
    let held = status(&url);
    std::thread::sleep(Duration::from_secs(8));
    let still = status(&url);
    assert_eq!(
        still["jobs"]["done"], held["jobs"]["done"],
        "no result is stored on a full disk"
    );
    assert_eq!(still["expirations"], 0, "heartbeats went on: {still}");
    assert!(
        still["jobs"]["pending"].as_u64().unwrap() > 0,
        "there was work left to refuse: {still}"
    );
    // Space returns: the campaign finishes by itself.
    std::fs::remove_file(&filler).unwrap();
    let freed_ms = unix_ms();
    wait_for("the campaign to finish", Duration::from_secs(120), || {
        let st = status(&url);
        (st["jobs"]["pending"] == 0 && st["jobs"]["leased"] == 0).then_some(())
    });
    for w in &mut workers {
        assert!(
            wait_exit(w, Duration::from_secs(30)).success(),
            "workers neither crash nor give up"
        );
    }
    let st = status(&url);
    assert_eq!(
        (
            st["jobs"]["done"].as_u64(),
            st["jobs"]["failed"].as_u64(),
            st["attempts"].as_u64()
        ),
        (Some(203), Some(0), Some(0)),
        "{st}"
    );
    drop(coord);
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(
        text.contains("nearly full") && text.contains("back"),
        "the coordinator said so in its log:\n{text}"
    );
    let checked = history::check(&db, std::slice::from_ref(&log), &logs);
    eprintln!("history checked: {checked:?}");
    let (reruns, wasted, first) = fault_figures(&db, freed_ms);
    eprintln!("FIGURES disk full: jobs re-run {reruns}, CPU-s lost {wasted:.1}, first result {} ms after space returned", first.map_or(-1, |t| t - freed_ms));
    let doctor: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "doctor",
        "--db",
        db.to_str().unwrap(),
        "--json",
    ]))
    .unwrap();
    assert_eq!(
        (doctor["healthy"].as_bool(), doctor["results"].as_u64()),
        (Some(true), Some(203)),
        "{doctor}"
    );
    assert_eq!(
        export_all(&db),
        reference_export(&campaign, &s),
        "results equal an undisturbed run"
    );
}

/// With the floor off (`--min-free-mb 0`) SQLite itself meets the full disk: writes fail
/// with "database or disk is full" and SQLite rolls their transactions back on its own.
/// Before `store::txn`, the connection was then left one transaction "deep" in sqlx's
/// count, and every later commit only released a savepoint inside a transaction that
/// never committed: acknowledged results no other connection saw and a restart lost. Here
/// the disk is filled to its last page while three workers deliver results, freed again,
/// the campaign finished, and the coordinator SIGKILLed: the file must hold everything.
#[test]
fn a_disk_full_to_the_last_byte_loses_nothing_acknowledged() {
    if !root() {
        return;
    }
    let s = Scratch::new("disk-full-0");
    let disk = Tmpfs::mount(&s.path("disk"), 16);
    let db = disk.0.join("c.db");
    let log = s.path("coordinator.log");
    let (mut coord, url) = Coord::start(&db, &log, 0);
    let campaign = s.write("df.toml", CAMPAIGN);
    coordctl_ok(&["submit", campaign.to_str().unwrap(), "--coordinator", &url]);
    let logs: Vec<_> = (0..3).map(|k| s.path(&format!("worker{k}.log"))).collect();
    let mut workers: Vec<_> = logs
        .iter()
        .map(|log| worker_logged(&url, &["--exit-when-idle"], log))
        .collect();
    let done = || status(&url)["jobs"]["done"].as_u64().unwrap();
    wait_for("the first results", Duration::from_secs(60), || {
        (done() >= 20).then_some(())
    });
    // Fill every last page: big writes, then small ones, until the disk says no.
    let filler = disk.0.join("filler");
    {
        use std::io::Write;
        let mut f = std::fs::File::create(&filler).unwrap();
        for chunk in [1 << 20, 4096, 512] {
            while f.write_all(&vec![0u8; chunk]).is_ok() {}
        }
    }
    assert!(
        disk.free() < 64 << 10,
        "the disk is full: {} bytes free",
        disk.free()
    );
    let full_ms = unix_ms();
    std::thread::sleep(Duration::from_secs(6));
    std::fs::remove_file(&filler).unwrap();
    wait_for("the campaign to finish", Duration::from_secs(120), || {
        let st = status(&url);
        (st["jobs"]["pending"] == 0 && st["jobs"]["leased"] == 0).then_some(())
    });
    for w in &mut workers {
        assert!(
            wait_exit(w, Duration::from_secs(30)).success(),
            "workers neither crash nor give up"
        );
    }
    let st = status(&url);
    assert_eq!(
        (st["jobs"]["done"].as_u64(), st["jobs"]["failed"].as_u64()),
        (Some(203), Some(0)),
        "{st}"
    );
    // No clean shutdown: what the coordinator acknowledged must already be in the file.
    coord.0.kill().unwrap();
    coord.0.wait().unwrap();
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(
        text.contains("disk is full"),
        "SQLite did meet the full disk (else this test proves nothing):\n{text}"
    );
    eprintln!(
        "\"disk is full\" errors: {}; connections replaced after a failed transaction: {}",
        text.matches("disk is full").count(),
        text.matches("replacing it").count()
    );
    let doctor: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "doctor",
        "--db",
        db.to_str().unwrap(),
        "--json",
    ]))
    .unwrap();
    assert_eq!(
        (doctor["healthy"].as_bool(), doctor["results"].as_u64()),
        (Some(true), Some(203)),
        "every acknowledged result is in the file: {doctor}"
    );
    let checked = history::check(&db, std::slice::from_ref(&log), &logs);
    eprintln!("history checked: {checked:?}");
    let (reruns, wasted, _) = fault_figures(&db, full_ms);
    eprintln!("FIGURES disk full to the last byte: jobs re-run {reruns}, CPU-s lost {wasted:.1}");
    assert_eq!(
        export_all(&db),
        reference_export(&campaign, &s),
        "results equal an undisturbed run"
    );
}
