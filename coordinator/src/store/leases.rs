//! Lease operations: grant, heartbeat, checkpoint, complete, fail, release, reap.
//! Every check of a lease (fencing) happens in the transaction that writes.

use sqlx::{QueryBuilder, Row, Sqlite, Transaction};

use super::Store;
use crate::error::{CoordError, CoordResult};
use crate::lease::{self, AfterError, LeasePolicy, LeaseView};
use crate::records::{Completion, LeaseCheck, LeaseGrant, Provenance};

async fn lease_view(tx: &mut Transaction<'_, Sqlite>, lease_id: i64) -> CoordResult<Option<LeaseView>> {
    let row = sqlx::query(
        "SELECT l.id, l.worker_id, l.expires_ms, l.state AS lstate, j.current_lease, j.state AS jstate
         FROM leases l JOIN jobs j ON j.id = l.job_id WHERE l.id = ?",
    )
    .bind(lease_id)
    .fetch_optional(&mut **tx)
    .await?;
    Ok(row.as_ref().map(view_of))
}

/// The fencing view of a row with columns id, worker_id, expires_ms, lstate, current_lease, jstate.
fn view_of(r: &sqlx::sqlite::SqliteRow) -> LeaseView {
    LeaseView {
        lease_id: r.get("id"),
        worker_id: r.get("worker_id"),
        expires_ms: r.get("expires_ms"),
        lease_state: r.get("lstate"),
        job_current_lease: r.get("current_lease"),
        job_state: r.get("jstate"),
    }
}

async fn fenced(tx: &mut Transaction<'_, Sqlite>, lease_id: u64, worker_id: u64, now: i64) -> CoordResult<()> {
    let view = lease_view(tx, lease_id as i64).await?;
    lease::fence(view.as_ref(), worker_id as i64, now).map_err(|reason| CoordError::Fenced { lease: lease_id, reason })
}

async fn job_of(tx: &mut Transaction<'_, Sqlite>, lease_id: u64) -> CoordResult<i64> {
    Ok(sqlx::query_scalar("SELECT job_id FROM leases WHERE id = ?").bind(lease_id as i64).fetch_one(&mut **tx).await?)
}

async fn touch_worker(tx: &mut Transaction<'_, Sqlite>, worker_id: u64, now: i64) -> CoordResult<()> {
    sqlx::query("UPDATE workers SET last_seen_ms = ? WHERE id = ?").bind(now).bind(worker_id as i64).execute(&mut **tx).await?;
    Ok(())
}

impl Store {
    /// Grants up to `max` leases on pending jobs, oldest first. With `remaining_s > 0`,
    /// phases whose finished jobs took longer on average than that are skipped.
    pub async fn acquire(
        &self,
        worker_id: u64,
        max: u32,
        remaining_s: u64,
        policy: &LeasePolicy,
        now: i64,
    ) -> CoordResult<Vec<LeaseGrant>> {
        let mut tx = self.pool.begin().await?;
        let known: Option<i64> =
            sqlx::query_scalar("SELECT id FROM workers WHERE id = ?").bind(worker_id as i64).fetch_optional(&mut *tx).await?;
        if known.is_none() {
            return Err(CoordError::NotFound(format!("worker {worker_id} (register first)")));
        }
        touch_worker(&mut tx, worker_id, now).await?;
        let mut too_long: Vec<String> = Vec::new();
        if remaining_s > 0 {
            let rows = sqlx::query("SELECT phase, AVG(wall_seconds) AS w FROM results GROUP BY phase").fetch_all(&mut *tx).await?;
            for r in rows {
                let w: f64 = r.get("w");
                if w > remaining_s as f64 {
                    too_long.push(r.get("phase"));
                }
            }
        }
        let rows = sqlx::query(
            "SELECT j.id, j.identity, j.phase, j.spec, j.leases, c.seed FROM jobs j JOIN campaigns c ON c.id = j.campaign_id
             WHERE j.state = 'pending' AND j.not_before_ms <= ? ORDER BY j.id LIMIT ?",
        )
        .bind(now)
        .bind((max as i64 + too_long.len() as i64 * 64).min(10_000))
        .fetch_all(&mut *tx)
        .await?;
        let chosen: Vec<sqlx::sqlite::SqliteRow> =
            rows.into_iter().filter(|r| !too_long.contains(&r.get::<String, _>("phase"))).take(max as usize).collect();
        if chosen.is_empty() {
            tx.commit().await?;
            return Ok(Vec::new());
        }
        let expires = policy.expiry(now);
        // One INSERT for all leases, one UPDATE for all jobs, one SELECT for their checkpoints.
        let mut insert = QueryBuilder::<Sqlite>::new(
            "INSERT INTO leases (job_id, attempt, worker_id, granted_ms, expires_ms, last_heartbeat_ms, state) ",
        );
        insert.push_values(&chosen, |mut b, r| {
            b.push_bind(r.get::<i64, _>("id"))
                .push_bind(r.get::<i64, _>("leases") + 1)
                .push_bind(worker_id as i64)
                .push_bind(now)
                .push_bind(expires)
                .push_bind(now)
                .push_bind("live");
        });
        insert.push(" RETURNING id, job_id");
        let lease_of: std::collections::HashMap<i64, i64> =
            insert.build().fetch_all(&mut *tx).await?.iter().map(|r| (r.get::<i64, _>("job_id"), r.get::<i64, _>("id"))).collect();
        let mut update = QueryBuilder::<Sqlite>::new("UPDATE jobs SET state = 'leased', leases = leases + 1, updated_ms = ");
        update.push_bind(now);
        update.push(", current_lease = CASE id");
        for (job, lease) in &lease_of {
            update.push(" WHEN ").push_bind(*job).push(" THEN ").push_bind(*lease);
        }
        update.push(" END WHERE id IN (");
        let mut sep = update.separated(", ");
        for job in lease_of.keys() {
            sep.push_bind(*job);
        }
        update.push(")");
        update.build().execute(&mut *tx).await?;
        let mut cps = QueryBuilder::<Sqlite>::new("SELECT job_id, data FROM checkpoints WHERE job_id IN (");
        let mut sep = cps.separated(", ");
        for job in lease_of.keys() {
            sep.push_bind(*job);
        }
        cps.push(")");
        let checkpoints: std::collections::HashMap<i64, Vec<u8>> =
            cps.build().fetch_all(&mut *tx).await?.iter().map(|r| (r.get::<i64, _>("job_id"), r.get::<Vec<u8>, _>("data"))).collect();
        let grants = chosen
            .iter()
            .map(|r| {
                let job_id: i64 = r.get("id");
                LeaseGrant {
                    lease_id: lease_of[&job_id] as u64,
                    job_id: job_id as u64,
                    identity: r.get("identity"),
                    attempt: (r.get::<i64, _>("leases") + 1) as u32,
                    spec_json: r.get("spec"),
                    checkpoint: checkpoints.get(&job_id).cloned().unwrap_or_default(),
                    expires_ms: expires,
                    campaign_seed: r.get::<i64, _>("seed") as u64,
                }
            })
            .collect();
        tx.commit().await?;
        Ok(grants)
    }

    /// Jobs still pending or leased, over all campaigns.
    pub async fn remaining_jobs(&self) -> CoordResult<u64> {
        let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM jobs WHERE state IN ('pending', 'leased')").fetch_one(&self.pool).await?;
        Ok(n as u64)
    }

    /// Extends every listed lease that is still valid; reports the others.
    pub async fn heartbeat(&self, worker_id: u64, lease_ids: &[u64], policy: &LeasePolicy, now: i64) -> CoordResult<Vec<LeaseCheck>> {
        let mut tx = self.pool.begin().await?;
        touch_worker(&mut tx, worker_id, now).await?;
        let mut out = Vec::with_capacity(lease_ids.len());
        for &id in lease_ids {
            match fenced(&mut tx, id, worker_id, now).await {
                Ok(()) => {
                    let expires = policy.expiry(now);
                    sqlx::query("UPDATE leases SET expires_ms = ?, last_heartbeat_ms = ? WHERE id = ?")
                        .bind(expires)
                        .bind(now)
                        .bind(id as i64)
                        .execute(&mut *tx)
                        .await?;
                    out.push(LeaseCheck { lease_id: id, valid: true, reason: String::new(), expires_ms: expires });
                }
                Err(CoordError::Fenced { reason, .. }) => {
                    out.push(LeaseCheck { lease_id: id, valid: false, reason: reason.to_string(), expires_ms: 0 })
                }
                Err(e) => return Err(e),
            }
        }
        tx.commit().await?;
        Ok(out)
    }

    /// Stores the latest checkpoint of a leased job.
    pub async fn put_checkpoint(
        &self,
        worker_id: u64,
        lease_id: u64,
        version: u32,
        data: &[u8],
        cpu_seconds: f64,
        now: i64,
    ) -> CoordResult<()> {
        let mut tx = self.pool.begin().await?;
        fenced(&mut tx, lease_id, worker_id, now).await?;
        let job_id = job_of(&mut tx, lease_id).await?;
        let hash = format!("{:016x}", goodbody_common::rng::stable_hash(data));
        // CPU time of earlier attempts carries over: when a new lease first checkpoints,
        // the previous lease's total becomes the base.
        let prior = sqlx::query("SELECT lease_id, cpu_seconds, base_cpu_seconds FROM checkpoints WHERE job_id = ?")
            .bind(job_id)
            .fetch_optional(&mut *tx)
            .await?;
        let base: f64 = match prior {
            Some(r) if r.get::<i64, _>("lease_id") != lease_id as i64 => {
                r.get::<f64, _>("base_cpu_seconds") + r.get::<f64, _>("cpu_seconds")
            }
            Some(r) => r.get("base_cpu_seconds"),
            None => 0.0,
        };
        sqlx::query(
            "INSERT INTO checkpoints (job_id, lease_id, version, data, hash, cpu_seconds, base_cpu_seconds, created_ms)
             VALUES (?, ?, ?, ?, ?, ?, ?, ?)
             ON CONFLICT(job_id) DO UPDATE SET lease_id = excluded.lease_id, version = excluded.version, data = excluded.data,
             hash = excluded.hash, cpu_seconds = excluded.cpu_seconds, base_cpu_seconds = excluded.base_cpu_seconds,
             created_ms = excluded.created_ms",
        )
        .bind(job_id)
        .bind(lease_id as i64)
        .bind(version as i64)
        .bind(data)
        .bind(&hash)
        .bind(cpu_seconds)
        .bind(base)
        .bind(now)
        .execute(&mut *tx)
        .await?;
        sqlx::query("UPDATE leases SET last_checkpoint_ms = ? WHERE id = ?").bind(now).bind(lease_id as i64).execute(&mut *tx).await?;
        tx.commit().await?;
        Ok(())
    }

    /// Stores a result and marks its job done. A repeat with the same lease is a
    /// harmless duplicate (returns true); any other stale lease is refused.
    pub async fn complete(
        &self,
        worker_id: u64,
        lease_id: u64,
        phase: &str,
        payload: &str,
        blob: &[u8],
        prov: &Provenance,
        now: i64,
    ) -> CoordResult<bool> {
        let c = Completion { lease_id, phase: phase.into(), payload: payload.into(), blob: blob.to_vec(), provenance: prov.clone() };
        let mut r = self.complete_many(worker_id, std::slice::from_ref(&c), now).await?;
        r.pop().expect("one answer per completion")
    }

    /// Stores many results in one transaction (group commit); each is fenced on its own
    /// and gets its own answer.
    pub async fn complete_many(&self, worker_id: u64, items: &[Completion], now: i64) -> CoordResult<Vec<CoordResult<bool>>> {
        if items.is_empty() {
            return Ok(Vec::new());
        }
        let mut tx = self.pool.begin().await?;
        let mut q = QueryBuilder::<Sqlite>::new(
            "SELECT l.id, l.worker_id, l.expires_ms, l.state AS lstate, l.attempt, l.job_id, j.current_lease, j.state AS jstate,
             j.phase FROM leases l JOIN jobs j ON j.id = l.job_id WHERE l.id IN (",
        );
        let mut sep = q.separated(", ");
        for c in items {
            sep.push_bind(c.lease_id as i64);
        }
        q.push(")");
        let rows: std::collections::HashMap<i64, sqlx::sqlite::SqliteRow> =
            q.build().fetch_all(&mut *tx).await?.into_iter().map(|r| (r.get::<i64, _>("id"), r)).collect();
        let mut answers: Vec<Option<CoordResult<bool>>> = Vec::with_capacity(items.len());
        let mut accepted: Vec<(&Completion, i64, i64)> = Vec::new(); // (completion, job, attempt)
        let mut seen = std::collections::HashSet::new();
        for c in items {
            let row = rows.get(&(c.lease_id as i64));
            let view = row.map(view_of);
            let verdict = match lease::fence(view.as_ref(), worker_id as i64, now) {
                Err(reason) => Err(reason),
                Ok(()) if !seen.insert(c.lease_id) => {
                    answers.push(Some(Ok(true)));
                    continue;
                }
                Ok(()) => Ok(()),
            };
            match verdict {
                Ok(()) => {
                    let r = row.expect("fenced-in lease");
                    let phase: String = r.get("phase");
                    if phase != c.phase {
                        answers.push(Some(Err(CoordError::InvalidArgument(format!("a {} result for a {phase} job", c.phase)))));
                        continue;
                    }
                    accepted.push((c, r.get("job_id"), r.get("attempt")));
                    answers.push(None);
                }
                Err(reason) => {
                    let same: Option<i64> = sqlx::query_scalar("SELECT job_id FROM results WHERE lease_id = ?")
                        .bind(c.lease_id as i64)
                        .fetch_optional(&mut *tx)
                        .await?;
                    answers.push(Some(if same.is_some() { Ok(true) } else { Err(CoordError::Fenced { lease: c.lease_id, reason }) }));
                }
            }
        }
        if !accepted.is_empty() {
            let mut cps = QueryBuilder::<Sqlite>::new("SELECT job_id, lease_id, cpu_seconds, base_cpu_seconds FROM checkpoints WHERE job_id IN (");
            let mut sep = cps.separated(", ");
            for (_, job, _) in &accepted {
                sep.push_bind(*job);
            }
            cps.push(")");
            let prior: std::collections::HashMap<i64, f64> = cps
                .build()
                .fetch_all(&mut *tx)
                .await?
                .iter()
                .map(|r| {
                    let job: i64 = r.get("job_id");
                    let lease: i64 = r.get("lease_id");
                    let this = accepted.iter().find(|a| a.1 == job).map(|a| a.0.lease_id as i64);
                    let base: f64 = r.get("base_cpu_seconds");
                    (job, if Some(lease) == this { base } else { base + r.get::<f64, _>("cpu_seconds") })
                })
                .collect();
            let mut insert = QueryBuilder::<Sqlite>::new(
                "INSERT INTO results (job_id, lease_id, phase, payload, blob, worker_id, host, slurm_job_id, slurm_array_job_id,
                 slurm_array_task_id, slurm_restart_count, attempt, cpu_seconds, wall_seconds, build, created_ms) ",
            );
            insert.push_values(&accepted, |mut b, (c, job, attempt)| {
                let p = &c.provenance;
                b.push_bind(*job)
                    .push_bind(c.lease_id as i64)
                    .push_bind(&c.phase)
                    .push_bind(&c.payload)
                    .push_bind(&c.blob)
                    .push_bind(worker_id as i64)
                    .push_bind(&p.host)
                    .push_bind(&p.slurm.job_id)
                    .push_bind(&p.slurm.array_job_id)
                    .push_bind(&p.slurm.array_task_id)
                    .push_bind(p.slurm.restart_count as i64)
                    .push_bind(*attempt)
                    .push_bind(p.cpu_seconds + prior.get(job).copied().unwrap_or(0.0))
                    .push_bind(p.wall_seconds)
                    .push_bind(&p.build)
                    .push_bind(now);
            });
            insert.build().execute(&mut *tx).await?;
            let ids = |sql: &str, leases: bool| {
                let mut q = QueryBuilder::<Sqlite>::new(sql);
                let mut sep = q.separated(", ");
                for (c, job, _) in &accepted {
                    sep.push_bind(if leases { c.lease_id as i64 } else { *job });
                }
                q.push(")");
                q
            };
            let mut jobs = QueryBuilder::<Sqlite>::new("UPDATE jobs SET state = 'done', current_lease = NULL, updated_ms = ");
            jobs.push_bind(now).push(" WHERE id IN (");
            let mut sep = jobs.separated(", ");
            for (_, job, _) in &accepted {
                sep.push_bind(*job);
            }
            jobs.push(")");
            jobs.build().execute(&mut *tx).await?;
            ids("UPDATE leases SET state = 'done' WHERE id IN (", true).build().execute(&mut *tx).await?;
            if !prior.is_empty() {
                ids("DELETE FROM checkpoints WHERE job_id IN (", false).build().execute(&mut *tx).await?;
            }
        }
        tx.commit().await?;
        Ok(answers.into_iter().map(|a| a.unwrap_or(Ok(false))).collect())
    }

    /// Records a job error: charges an attempt, then retries after backoff or fails.
    pub async fn fail(&self, worker_id: u64, lease_id: u64, error: &str, now: i64) -> CoordResult<()> {
        let mut tx = self.pool.begin().await?;
        fenced(&mut tx, lease_id, worker_id, now).await?;
        let job_id = job_of(&mut tx, lease_id).await?;
        let r = sqlx::query("SELECT attempts, max_attempts, backoff_ms FROM jobs WHERE id = ?").bind(job_id).fetch_one(&mut *tx).await?;
        let attempts = r.get::<i64, _>("attempts") + 1;
        let (state, not_before) = match lease::after_error(attempts, r.get("max_attempts"), r.get("backoff_ms"), now) {
            AfterError::Fail => ("failed", 0),
            AfterError::Retry { not_before_ms } => ("pending", not_before_ms),
        };
        let error: String = error.chars().take(4000).collect();
        sqlx::query(
            "UPDATE jobs SET state = ?, attempts = ?, last_error = ?, not_before_ms = ?, current_lease = NULL, updated_ms = ? WHERE id = ?",
        )
        .bind(state)
        .bind(attempts)
        .bind(&error)
        .bind(not_before)
        .bind(now)
        .bind(job_id)
        .execute(&mut *tx)
        .await?;
        sqlx::query("UPDATE leases SET state = 'failed' WHERE id = ?").bind(lease_id as i64).execute(&mut *tx).await?;
        tx.commit().await?;
        Ok(())
    }

    /// Gives leases back without charging an attempt (preemption, shutdown). Leases
    /// that are no longer valid are skipped: there is nothing left to release.
    pub async fn release(&self, worker_id: u64, lease_ids: &[u64], now: i64) -> CoordResult<u64> {
        let mut tx = self.pool.begin().await?;
        let mut released = 0;
        for &id in lease_ids {
            if fenced(&mut tx, id, worker_id, now).await.is_err() {
                continue;
            }
            let job_id = job_of(&mut tx, id).await?;
            sqlx::query(
                "UPDATE jobs SET state = 'pending', preemptions = preemptions + 1, current_lease = NULL, not_before_ms = 0,
                 updated_ms = ? WHERE id = ?",
            )
            .bind(now)
            .bind(job_id)
            .execute(&mut *tx)
            .await?;
            sqlx::query("UPDATE leases SET state = 'released' WHERE id = ?").bind(id as i64).execute(&mut *tx).await?;
            released += 1;
        }
        tx.commit().await?;
        Ok(released)
    }

    /// Returns the jobs of expired leases to pending (failing those that lost too many).
    pub async fn reap(&self, policy: &LeasePolicy, now: i64) -> CoordResult<u64> {
        let mut tx = self.pool.begin().await?;
        let rows = sqlx::query(
            "SELECT l.id, l.job_id, l.granted_ms, l.last_checkpoint_ms, l.last_heartbeat_ms, j.expirations
             FROM leases l JOIN jobs j ON j.id = l.job_id WHERE l.state = 'live' AND l.expires_ms <= ?",
        )
        .bind(now)
        .fetch_all(&mut *tx)
        .await?;
        for r in &rows {
            let lease_id: i64 = r.get("id");
            let job_id: i64 = r.get("job_id");
            let wasted = lease::wasted_seconds(r.get("granted_ms"), r.get("last_checkpoint_ms"), r.get("last_heartbeat_ms"));
            let expirations = r.get::<i64, _>("expirations") + 1;
            let (state, error) = if expirations >= policy.max_lost_leases {
                ("failed", Some(format!("lost its lease {expirations} times (workers crashed or hung)")))
            } else {
                ("pending", None)
            };
            sqlx::query(
                "UPDATE jobs SET state = ?, expirations = ?, wasted_seconds = wasted_seconds + ?, current_lease = NULL,
                 last_error = COALESCE(?, last_error), updated_ms = ? WHERE id = ? AND current_lease = ?",
            )
            .bind(state)
            .bind(expirations)
            .bind(wasted)
            .bind(error)
            .bind(now)
            .bind(job_id)
            .bind(lease_id)
            .execute(&mut *tx)
            .await?;
            sqlx::query("UPDATE leases SET state = 'expired' WHERE id = ?").bind(lease_id).execute(&mut *tx).await?;
        }
        tx.commit().await?;
        Ok(rows.len() as u64)
    }

    /// On coordinator start: gives every live lease a grace window so that connected
    /// workers re-attach instead of losing their work.
    pub async fn grant_restart_grace(&self, policy: &LeasePolicy, now: i64) -> CoordResult<u64> {
        let r = sqlx::query("UPDATE leases SET expires_ms = MAX(expires_ms, ?) WHERE state = 'live'")
            .bind(policy.after_restart(0, now))
            .execute(&self.pool)
            .await?;
        Ok(r.rows_affected())
    }
}
