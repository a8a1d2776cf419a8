//! What a job computes, as text: the input of its **content key**, so that two jobs with
//! the same content give the same result bits wherever they are defined (another
//! campaign, another database) and a result can be reused instead of computed again.
//!
//! The content is the job's kind, the **science version** of that kind, its spec as
//! stored (canonical JSON: fields in declaration order, floats in shortest round-trip
//! form), and, for the kinds that draw random numbers, the campaign seed and the job's
//! identity (its random stream is `Rng::for_job(seed, identity)`). A sweep draws none:
//! the same design swept with the same grid and settings is the same job in any
//! campaign. Hashing is the caller's (the coordinator's digest).
//!
//! **Invariant:** a change that alters any result of a kind bumps that kind's version in
//! [`SCIENCE_VERSIONS`]; `common/tests/science_version.rs` fails when a golden result of a
//! kind changes while its version does not.

use super::JobSpec;

/// The science version of each job kind, by the kind's stored name.
pub const SCIENCE_VERSIONS: [(&str, u32); 7] = [
    ("sweep", 1),
    ("general_sweep", 1),
    ("training", 1),
    ("general_training", 1),
    ("coopt", 1),
    ("general_coopt", 1),
    ("noop", 1),
];

impl JobSpec {
    /// The kind's stored name (the spec's `kind` tag).
    pub fn kind(&self) -> &'static str {
        match self {
            JobSpec::Sweep { .. } => "sweep",
            JobSpec::GeneralSweep(_) => "general_sweep",
            JobSpec::Training { .. } => "training",
            JobSpec::GeneralTraining { .. } => "general_training",
            JobSpec::Coopt { .. } => "coopt",
            JobSpec::GeneralCoopt { .. } => "general_coopt",
            JobSpec::Noop { .. } => "noop",
        }
    }

    /// The science version of this job's kind.
    pub fn science_version(&self) -> u32 {
        let kind = self.kind();
        SCIENCE_VERSIONS
            .iter()
            .find(|(k, _)| *k == kind)
            .map_or(0, |(_, v)| *v)
    }

    /// Whether the result depends on the job's random stream (and so on the campaign
    /// seed and the identity).
    pub fn draws_random_numbers(&self) -> bool {
        !matches!(
            self,
            JobSpec::Sweep { .. } | JobSpec::GeneralSweep(_) | JobSpec::Noop { .. }
        )
    }

    /// The text a content key hashes (module docs).
    pub fn content(&self, campaign_seed: u64, identity: &str) -> String {
        // Serializing a spec cannot fail: it holds no maps with non-string keys and
        // no values serde refuses.
        let spec = serde_json::to_string(self).unwrap_or_default();
        let mut text = format!(
            "goodbody job content 1\nkind {}\nscience version {}\nspec {spec}\n",
            self.kind(),
            self.science_version()
        );
        if self.draws_random_numbers() {
            text.push_str(&format!("seed {campaign_seed}\nidentity {identity}\n"));
        }
        text
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::campaign;

    const CAMPAIGN: &str = r#"
name = "c"
seed = 1
[sweep]
sensor_points = 3
weight_points = 5
[training]
protocol = "reference"
methods = ["random_search"]
seeds = 1
max_evals = 10
"#;

    #[test]
    fn every_kind_has_a_version_and_the_key_text_names_what_it_depends_on() {
        let c = campaign::parse(CAMPAIGN, "c.toml").unwrap();
        let sweep = c
            .jobs
            .iter()
            .find(|j| matches!(j.spec, JobSpec::Sweep { .. }))
            .unwrap();
        let train = c
            .jobs
            .iter()
            .find(|j| matches!(j.spec, JobSpec::Training { .. }))
            .unwrap();
        assert!(SCIENCE_VERSIONS.iter().all(|(_, v)| *v >= 1));
        assert_eq!(sweep.spec.science_version(), 1);
        // A sweep's content is the same under any seed and identity; a training run's is not.
        assert_eq!(sweep.spec.content(1, "a"), sweep.spec.content(2, "b"));
        assert_ne!(
            train.spec.content(1, &train.identity),
            train.spec.content(2, &train.identity)
        );
        assert_ne!(
            train.spec.content(1, "x"),
            train.spec.content(1, &train.identity)
        );
        assert!(train
            .spec
            .content(1, &train.identity)
            .contains("kind training\nscience version 1\n"));
        // Different specs, different content.
        let other = c
            .jobs
            .iter()
            .filter(|j| matches!(j.spec, JobSpec::Sweep { .. }))
            .nth(1)
            .unwrap();
        assert_ne!(sweep.spec.content(1, ""), other.spec.content(1, ""));
    }
}
