//! A lease as both ends know it: the coordinator grants it, the worker runs its job.
//! One type for both ends, converted to and from protobuf here.

use crate::v1 as pb;

/// One job leased to one worker for one attempt.
#[derive(Debug, Clone, PartialEq)]
pub struct Lease {
    /// Lease id (what every heartbeat, checkpoint and result is fenced by).
    pub lease_id: u64,
    /// The job's id in the coordinator's database.
    pub job_id: u64,
    /// The job's identity within its campaign (its random stream's key).
    pub identity: String,
    /// Attempt number (1 for the first lease of the job).
    pub attempt: u32,
    /// The job spec, JSON.
    pub spec_json: String,
    /// The checkpoint to resume from (empty: start).
    pub checkpoint: Vec<u8>,
    /// Expiry, milliseconds since the Unix epoch on the coordinator's clock.
    pub expires_ms: i64,
    /// The campaign's seed, which with the job's identity keys its random stream.
    pub campaign_seed: u64,
}

impl From<Lease> for pb::Lease {
    fn from(l: Lease) -> Self {
        Self {
            lease_id: l.lease_id,
            job_id: l.job_id,
            identity: l.identity,
            attempt: l.attempt,
            spec_json: l.spec_json,
            checkpoint: l.checkpoint,
            expires_at_ms: l.expires_ms.max(0) as u64,
            campaign_seed: l.campaign_seed,
        }
    }
}

impl From<pb::Lease> for Lease {
    fn from(l: pb::Lease) -> Self {
        Self {
            lease_id: l.lease_id,
            job_id: l.job_id,
            identity: l.identity,
            attempt: l.attempt,
            spec_json: l.spec_json,
            checkpoint: l.checkpoint,
            expires_ms: i64::try_from(l.expires_at_ms).unwrap_or(i64::MAX),
            campaign_seed: l.campaign_seed,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lease_survives_the_wire_unchanged() {
        let l = Lease {
            lease_id: 3,
            job_id: 9,
            identity: "sweep/d0079".into(),
            attempt: 2,
            spec_json: "{}".into(),
            checkpoint: vec![1, 2, 3],
            expires_ms: 1_700_000_000_123,
            campaign_seed: 11,
        };
        assert_eq!(Lease::from(pb::Lease::from(l.clone())), l);
    }
}
