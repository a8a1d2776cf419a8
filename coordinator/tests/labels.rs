//! What jobs are counted under (`status --by method|design`), for the paper's model and a
//! general one, and the migration that labels the jobs stored before the labels had
//! columns: both from common's `JobSpec::labels`, never from a spec's JSON.

use goodbody_coordinator::millis::Millis;
use goodbody_coordinator::records::GroupBy;
use goodbody_coordinator::store::Store;
use goodbody_test_support::{rt, Scratch};
use sqlx::Connection;

/// A general model (three sensors) and the paper's, training and co-optimization of each,
/// and a sweep of three general designs.
const CAMPAIGNS: [&str; 2] = [
    r#"name = "three"
seed = 1
[body]
sensors = 3
wiring = "full"
[sweep]
sensor_points = 3
weight_points = 3
policies = 9
[training]
methods = ["random_search", "de_rand_1_bin"]
seeds = 2
designs = [0, 36]
max_evals = 10
[coopt]
variants = ["coopt", "baseline"]
seeds = 1
baseline = [[0.5, 0.5], [0.5, 0.0], [0.5, -0.5]]
"#,
    r#"name = "paper"
seed = 1
[training]
methods = ["separable_nes"]
seeds = 3
designs = [36, 5]
max_evals = 10
[coopt]
variants = ["coopt"]
seeds = 2
"#,
];

/// `(group, total)` per group, in the status's order.
async fn counts(store: &Store, by: GroupBy) -> Vec<(String, u64)> {
    let s = store
        .status(by, Millis::new(1_000), Millis::new(0))
        .await
        .unwrap();
    s.groups
        .iter()
        .map(|g| (g.group.clone(), g.pending + g.leased + g.done + g.failed))
        .collect()
}

fn sorted(mut v: Vec<(String, u64)>) -> Vec<(String, u64)> {
    v.sort();
    v
}

fn pairs(v: &[(&str, u64)]) -> Vec<(String, u64)> {
    v.iter().map(|(g, n)| (g.to_string(), *n)).collect()
}

async fn submitted(scratch: &Scratch) -> (Store, std::path::PathBuf) {
    let path = scratch.path("c.db");
    let store = Store::open(&path).await.unwrap();
    for (i, text) in CAMPAIGNS.iter().enumerate() {
        let c = goodbody_common::campaign::parse(text, &format!("c{i}.toml")).unwrap();
        store.submit(&c, text, Millis::new(0)).await.unwrap();
    }
    (store, path)
}

#[test]
fn every_models_training_and_coopt_jobs_count_under_their_method_and_design() {
    rt().block_on(async {
        let scratch = Scratch::new("labels");
        let (store, _) = submitted(&scratch).await;
        // The general sweep covers all 729 designs of three sensors on 3 points.
        assert_eq!(
            sorted(counts(&store, GroupBy::Method).await),
            sorted(pairs(&[
                ("baseline", 1),
                ("coopt", 1 + 2),
                ("de_rand_1_bin", 4),
                ("random_search", 4),
                ("separable_nes", 6),
                ("sweep", 729),
            ]))
        );
        let by_design = counts(&store, GroupBy::Design).await;
        // Designs in numeric order (5 before 36), then the co-optimization runs, which
        // move the body, under their phase.
        let head: Vec<_> = by_design.iter().take(3).cloned().collect();
        assert_eq!(head, pairs(&[("0", 1 + 4), ("1", 1), ("2", 1)]));
        let find = |g: &str| by_design.iter().find(|(name, _)| name == g).map(|p| p.1);
        assert_eq!(
            find("5"),
            Some(1 + 3),
            "the general sweep's design 5 and the paper's training on design 5"
        );
        assert_eq!(find("36"), Some(1 + 4 + 3));
        assert_eq!(find("728"), Some(1));
        assert_eq!(by_design.last(), Some(&("coopt".to_string(), 4)));
        assert_eq!(by_design.len(), 729 + 1);
        let position = |g: &str| by_design.iter().position(|(name, _)| name == g).unwrap();
        assert!(position("5") < position("36") && position("36") < position("100"));
        store.close().await;
    });
}

#[test]
fn the_labels_migration_labels_the_jobs_stored_before_it_as_submission_does() {
    rt().block_on(async {
        let scratch = Scratch::new("labels-migration");
        let (store, path) = submitted(&scratch).await;
        let by_method = counts(&store, GroupBy::Method).await;
        let by_design = counts(&store, GroupBy::Design).await;
        store.close().await;
        // The database as schema 11 left it: no design column, and the methods wrong (as
        // an older build that read only the paper's specs stored them).
        let opts = sqlx::sqlite::SqliteConnectOptions::new().filename(&path);
        let mut c = sqlx::sqlite::SqliteConnection::connect_with(&opts)
            .await
            .unwrap();
        sqlx::raw_sql(
            "ALTER TABLE jobs DROP COLUMN design; UPDATE jobs SET method = phase;
             DELETE FROM schema_migrations WHERE version = 12;",
        )
        .execute(&mut c)
        .await
        .unwrap();
        c.close().await.unwrap();
        let store = Store::open(&path).await.unwrap();
        assert_eq!(counts(&store, GroupBy::Method).await, by_method);
        assert_eq!(counts(&store, GroupBy::Design).await, by_design);
        store.close().await;
    });
}
