//! Hosts for the fault tests between machines: network namespaces on this machine, one
//! for the coordinator and one per group of workers, each group joined to the
//! coordinator's namespace by its own veth pair (coordinator side `10.231.K.1`, group
//! side `10.231.K.2`). No route leads out of them. A partition is a link taken down on
//! the coordinator's side (the machines have neither netem nor iptables): packets are
//! dropped, connections hang instead of being refused, as behind a failed switch. One
//! direction alone is cut by a blackhole route on the coordinator's side.
//!
//! Everything is removed when the [`Hosts`] value is dropped, on every exit path
//! including a failed assertion; it needs root (`Hosts::available` says why not).

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};

fn ip(args: &[&str]) {
    let out = Command::new("ip")
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("ip: {e}"));
    assert!(
        out.status.success(),
        "ip {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The namespaces of one test.
pub struct Hosts {
    prefix: String,
    groups: u32,
    /// Whether a second coordinator host was added ([`Hosts::add_second_coordinator_host`]).
    second: bool,
}

impl Hosts {
    /// Whether the namespaces can be made here (root and `ip`); why not otherwise.
    pub fn available() -> Result<(), String> {
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } != 0 {
            return Err("needs root (network namespaces)".into());
        }
        match Command::new("ip").args(["netns", "list"]).output() {
            Ok(o) if o.status.success() => Ok(()),
            _ => Err("needs `ip netns` (iproute2)".into()),
        }
    }

    /// A coordinator host and `groups` worker hosts.
    pub fn up(groups: u32) -> Self {
        static N: AtomicU32 = AtomicU32::new(0);
        let prefix = format!(
            "gb{}{}",
            std::process::id() % 100_000,
            N.fetch_add(1, Ordering::Relaxed)
        );
        let h = Hosts {
            prefix,
            groups,
            second: false,
        };
        let c = h.coordinator_ns();
        ip(&["netns", "add", &c]);
        ip(&["-n", &c, "link", "set", "lo", "up"]);
        for k in 1..=groups {
            let w = h.group_ns(k);
            ip(&["netns", "add", &w]);
            ip(&["-n", &w, "link", "set", "lo", "up"]);
            h.join(
                &c,
                &format!("{}c{k}", h.prefix),
                &format!("{}w{k}", h.prefix),
                k,
                231,
            );
        }
        h
    }

    /// Adds a second coordinator host, joined to every group by a veth pair of its own
    /// (its side `10.232.K.1`, the group's `10.232.K.2`): where a coordinator restored
    /// from a replica carries on once the first host is gone.
    pub fn add_second_coordinator_host(&mut self) {
        let d = self.second_coordinator_ns();
        ip(&["netns", "add", &d]);
        ip(&["-n", &d, "link", "set", "lo", "up"]);
        self.second = true;
        for k in 1..=self.groups {
            let (a, b) = (
                format!("{}d{k}", self.prefix),
                format!("{}v{k}", self.prefix),
            );
            self.join(&d, &a, &b, k, 232);
        }
    }

    /// The second coordinator host's namespace.
    pub fn second_coordinator_ns(&self) -> String {
        format!("{}d", self.prefix)
    }

    /// The second coordinator host's address as group `k` reaches it.
    pub fn second_coordinator_ip(&self, k: u32) -> String {
        format!("10.232.{k}.1")
    }

    /// Tears the first coordinator host down: its namespace deleted, and with it its end
    /// of every link (kill its processes first).
    pub fn tear_down_coordinator_host(&self) {
        ip(&["netns", "del", &self.coordinator_ns()]);
    }

    /// Joins coordinator host `host` to group `k` by a veth pair (`host_dev` on its side
    /// at `10.NET.K.1`, `group_dev` on the group's at `10.NET.K.2`), both ends up.
    fn join(&self, host: &str, host_dev: &str, group_dev: &str, k: u32, net: u8) {
        let w = self.group_ns(k);
        ip(&[
            "link", "add", host_dev, "netns", host, "type", "veth", "peer", "name", group_dev,
            "netns", &w,
        ]);
        ip(&[
            "-n",
            host,
            "addr",
            "add",
            &format!("10.{net}.{k}.1/24"),
            "dev",
            host_dev,
        ]);
        ip(&[
            "-n",
            &w,
            "addr",
            "add",
            &format!("10.{net}.{k}.2/24"),
            "dev",
            group_dev,
        ]);
        ip(&["-n", host, "link", "set", host_dev, "up"]);
        ip(&["-n", &w, "link", "set", group_dev, "up"]);
    }

    /// The coordinator's namespace.
    pub fn coordinator_ns(&self) -> String {
        format!("{}c", self.prefix)
    }

    /// Worker group `k`'s namespace (1-based).
    pub fn group_ns(&self, k: u32) -> String {
        format!("{}w{k}", self.prefix)
    }

    /// The coordinator's address as group `k` reaches it.
    pub fn coordinator_ip(&self, k: u32) -> String {
        format!("10.231.{k}.1")
    }

    /// Takes group `k`'s link down (a partition) or brings it up again (healing).
    pub fn link(&self, k: u32, up: bool) {
        ip(&[
            "-n",
            &self.coordinator_ns(),
            "link",
            "set",
            &format!("{}c{k}", self.prefix),
            if up { "up" } else { "down" },
        ]);
    }

    /// Cuts one direction of group `k`'s link (or mends it): packets from the
    /// coordinator's host to the group's are dropped — a blackhole route for the group's
    /// address, more specific than the link's own — while the group's packets still
    /// arrive. Requests get through and their answers are lost.
    pub fn one_way(&self, k: u32, cut: bool) {
        let host = format!("10.231.{k}.2/32");
        ip(&[
            "-n",
            &self.coordinator_ns(),
            "route",
            if cut { "add" } else { "del" },
            "blackhole",
            &host,
        ]);
    }

    /// Packets received and sent by the coordinator's end of group `k`'s link.
    pub fn packets(&self, k: u32) -> (u64, u64) {
        let dev = format!("{}c{k}", self.prefix);
        let out = Command::new("ip")
            .args([
                "-n",
                &self.coordinator_ns(),
                "-j",
                "-s",
                "link",
                "show",
                "dev",
                &dev,
            ])
            .output()
            .unwrap();
        let v: serde_json::Value = serde_json::from_slice(&out.stdout)
            .unwrap_or_else(|e| panic!("ip -j link show {dev}: {e}"));
        let stats = &v[0]["stats64"];
        (
            stats["rx"]["packets"].as_u64().unwrap(),
            stats["tx"]["packets"].as_u64().unwrap(),
        )
    }

    /// A command run inside namespace `ns`.
    pub fn command(ns: &str, program: &Path) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", ns]).arg(program);
        c
    }

    /// Starts a process inside `ns` (`ip netns exec` execs it: the child is the program).
    pub fn spawn(ns: &str, program: &Path, args: &[&str], log: &Path) -> Child {
        Self::command(ns, program)
            .args(args)
            .env("GOODBODY_LOG", "info,goodbody::history=debug")
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(log).unwrap())
            .spawn()
            .unwrap_or_else(|e| panic!("start {} in {ns}: {e}", program.display()))
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        // Deleting a namespace deletes its end of every veth pair, and so the pair.
        for k in 1..=self.groups {
            let _ = Command::new("ip")
                .args(["netns", "del", &self.group_ns(k)])
                .output();
        }
        let _ = Command::new("ip")
            .args(["netns", "del", &self.coordinator_ns()])
            .output();
        if self.second {
            let _ = Command::new("ip")
                .args(["netns", "del", &self.second_coordinator_ns()])
                .output();
        }
    }
}

/// Runs coordctl inside namespace `ns` to completion; its standard output (a failure
/// panics, naming the arguments and coordctl's error output).
pub fn coordctl_in(ns: &str, args: &[&str]) -> String {
    let out = Hosts::command(ns, &crate::bin("coordctl"))
        .args(args)
        .env("GOODBODY_LOG", "warn")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "coordctl {args:?} in {ns}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// CPU seconds (user + system) a process has used, from `/proc/PID/stat`.
pub fn cpu_seconds(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    let after = stat.rsplit_once(')').map(|(_, r)| r).unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    // Fields 14 and 15 (utime, stime), counted from 1 with the command as field 2.
    let ticks: f64 = [11, 12]
        .iter()
        .filter_map(|i| f.get(*i)?.parse::<f64>().ok())
        .sum();
    // SAFETY: sysconf has no preconditions.
    ticks / unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64
}
