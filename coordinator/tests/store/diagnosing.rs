//! The diagnosis (`coordctl doctor`): what a file is, and whether its counts agree.

use super::*;
use goodbody_coordinator::millis::Millis;
use goodbody_coordinator::store::doctor::diagnose;
use sqlx::Connection;

#[test]
fn the_diagnosis_tells_an_empty_file_a_sound_database_and_one_whose_counts_disagree() {
    rt().block_on(async {
        let scratch = Scratch::new("store-doctor");
        // A file of no bytes is a new campaign database, and sound.
        let empty = scratch.write("empty.db", "");
        let d = diagnose(&empty).await.unwrap();
        assert_eq!((d.kind.as_str(), d.healthy), ("empty", true), "{d:?}");
        // A campaign with one job done: sound, counted by state.
        let path = scratch.path("c.db");
        let store = Store::open(&path).await.unwrap();
        store
            .submit(&noop_campaign("d", 3), "", Millis::new(0))
            .await
            .unwrap();
        let w = store
            .register_worker(&WorkerRegistration::default(), Millis::new(0))
            .await
            .unwrap();
        let policy = LeasePolicy::default();
        let g = store
            .acquire(w, 1, 0, &policy, Millis::new(1_000))
            .await
            .unwrap();
        let output = serde_json::to_string(&goodbody_common::job::JobOutput::Noop).unwrap();
        store
            .complete(
                w,
                noop(g[0].lease(), &output, &Provenance::default()),
                Millis::new(2_000),
            )
            .await
            .unwrap();
        store.close().await;
        let d = diagnose(&path).await.unwrap();
        assert_eq!(d.kind, "goodbody");
        assert_eq!(d.schema_version, d.known_version);
        assert!(d.healthy, "{d:?}");
        assert_eq!(d.results, 1);
        assert_eq!(
            d.jobs,
            vec![("done".to_string(), 1), ("pending".to_string(), 2)]
        );
        assert!(d.checks.iter().all(|c| c.violations == 0));
        // Its result deleted behind the store's back: the done job without one is found.
        let opts = sqlx::sqlite::SqliteConnectOptions::new().filename(&path);
        let mut c = sqlx::sqlite::SqliteConnection::connect_with(&opts)
            .await
            .unwrap();
        sqlx::raw_sql("DELETE FROM results")
            .execute(&mut c)
            .await
            .unwrap();
        c.close().await.unwrap();
        let before = std::fs::read(&path).unwrap();
        let d = diagnose(&path).await.unwrap();
        assert!(!d.healthy);
        let broken: Vec<(&str, u64)> = d
            .checks
            .iter()
            .filter(|c| c.violations > 0)
            .map(|c| (c.what.as_str(), c.violations))
            .collect();
        assert_eq!(broken, vec![("done jobs without a result", 1)]);
        assert_eq!(
            std::fs::read(&path).unwrap(),
            before,
            "the diagnosis changed nothing"
        );
        // Another program's database is named as such.
        let foreign = scratch.path("foreign.db");
        let opts = sqlx::sqlite::SqliteConnectOptions::new()
            .filename(&foreign)
            .create_if_missing(true);
        let mut c = sqlx::sqlite::SqliteConnection::connect_with(&opts)
            .await
            .unwrap();
        sqlx::raw_sql("CREATE TABLE photos (id INTEGER PRIMARY KEY)")
            .execute(&mut c)
            .await
            .unwrap();
        c.close().await.unwrap();
        let d = diagnose(&foreign).await.unwrap();
        assert_eq!((d.kind.as_str(), d.healthy), ("foreign", false));
    });
}
