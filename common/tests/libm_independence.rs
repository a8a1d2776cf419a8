//! goodbody's elementary functions give the same bits whichever variant of the platform's
//! libm is loaded. The test runs itself twice as a child process, once with glibc's FMA
//! code paths masked (`GLIBC_TUNABLES`), and compares hashes of many results: ours must
//! match; libm's own, on a CPU with FMA, do not (which is why goodbody has its own).

use std::process::Command;

use goodbody_common::rng::Rng;
use goodbody_common::{math, trig};

const TEST: &str = "elementary_functions_give_the_same_bits_whichever_libm_variant_loads";
const MASK: &str = "glibc.cpu.hwcaps=-AVX2,-FMA,-FMA4,-AVX";

/// FNV-1a over the bits of every value.
fn hash(values: impl Iterator<Item = f64>) -> u64 {
    values.fold(0xcbf2_9ce4_8422_2325, |h, v| {
        v.to_bits()
            .to_le_bytes()
            .iter()
            .fold(h, |h, &b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
    })
}

/// `(ours, libm's)` hashes over the same arguments.
fn hashes() -> (u64, u64) {
    let mut rng = Rng::seed(77);
    let args: Vec<(f64, f64, f64)> = (0..200_000)
        .map(|_| {
            (
                rng.uniform(),
                40.0 * rng.uniform() - 20.0,
                120.0 * rng.uniform() - 60.0,
            )
        })
        .collect();
    let ours = hash(args.iter().flat_map(|&(u, e, a)| {
        let (s, c) = trig::sin_cos(a);
        [
            math::ln(u),
            math::exp(e),
            math::powf(2.0 * u, 1.0 / 16.0),
            s,
            c,
        ]
    }));
    let libm = hash(args.iter().flat_map(|&(u, e, a)| {
        [
            u.ln(),
            e.exp(),
            (2.0 * u).powf(1.0 / 16.0),
            a.sin(),
            a.cos(),
        ]
    }));
    (ours, libm)
}

fn child(mask: bool) -> (u64, u64) {
    let mut cmd = Command::new(std::env::current_exe().expect("test binary"));
    cmd.args(["--exact", TEST, "--nocapture", "--test-threads=1"])
        .env("GOODBODY_HASH_CHILD", "1");
    if mask {
        cmd.env("GLIBC_TUNABLES", MASK);
    } else {
        cmd.env_remove("GLIBC_TUNABLES");
    }
    let out = cmd.output().expect("run the test binary");
    let text = String::from_utf8_lossy(&out.stdout);
    // libtest may print the test's name on the same line before the child's output.
    let line = text
        .lines()
        .find_map(|l| l.split("hashes ").nth(1))
        .unwrap_or_else(|| panic!("child printed no hashes: {text}"));
    let mut it = line
        .split_whitespace()
        .map(|h| u64::from_str_radix(h, 16).expect("hex"));
    (it.next().expect("ours"), it.next().expect("libm"))
}

#[test]
fn elementary_functions_give_the_same_bits_whichever_libm_variant_loads() {
    if std::env::var_os("GOODBODY_HASH_CHILD").is_some() {
        let (ours, libm) = hashes();
        println!("hashes {ours:016x} {libm:016x}");
        return;
    }
    let (plain, masked) = (child(false), child(true));
    assert_eq!(
        plain.0, masked.0,
        "goodbody's functions changed with the libm variant"
    );
    assert_eq!(plain.0, hashes().0, "and they match this process");
    if plain.1 == masked.1 {
        eprintln!("note: libm gave the same bits with its FMA paths masked (no FMA on this CPU, or another libm)");
    } else {
        eprintln!("libm's own results differ between its variants ({:016x} vs {:016x}); goodbody's do not", plain.1, masked.1);
    }
}
