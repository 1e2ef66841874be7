#![cfg(feature = "train")]
//! Sharded data generation (issue #27): shard data sets written to files and merged are
//! exactly the data set and counts of one process, whatever the shard count; a missing,
//! duplicated, foreign or damaged shard is refused by name.

use dual_loop::shard::{Fingerprint, Shard, ShardError};
use dual_loop::training::{
    DaggerJob, ShardHeader, generate_dataset_counted, merge_dataset_shards, read_dataset_shard,
    write_shard_file,
};
use dual_loop::{DualLoopDesign, DualLoopSettings, Error, HelixSampler};
use rov_alloc::ThrusterLayout;
use rov_model::Rov5Dof;
use std::path::PathBuf;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dl-shards-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn paper_design() -> dual_loop::DualLoopDesign5<Rov5Dof, 6> {
    DualLoopDesign::new(
        Rov5Dof::paper(),
        ThrusterLayout::paper(),
        DualLoopSettings::paper(),
    )
    .unwrap()
}

#[test]
fn merged_shards_are_the_one_process_data_set() {
    let design = paper_design();
    let missions = HelixSampler {
        samples: 8,
        ..Default::default()
    }
    .missions(design.vehicle(), 5, 3);
    let (whole, counts) = generate_dataset_counted(&design, &missions, 2, None).unwrap();
    assert!(whole.len() > 30, "{} samples", whole.len());
    let fp = Fingerprint::new().str("test job").u64(5).finish();
    // 8 shards of 5 missions: three of them are empty, which must merge as well.
    for n in [1usize, 3, 8] {
        let dir = scratch(&format!("n{n}"));
        for k in 1..=n {
            let shard = Shard::new(k, n).unwrap();
            let (data, c) =
                generate_dataset_counted(&design, shard.of(&missions), 1, None).unwrap();
            let path = dir.join(format!("round0-{}.bin", shard.file_stem()));
            write_shard_file(
                &path,
                &ShardHeader {
                    shard,
                    fingerprint: fp,
                    total_missions: missions.len(),
                },
                &data,
                &c,
            )
            .unwrap();
            let back = read_dataset_shard(&path).unwrap();
            assert_eq!(back.data, data, "round trip of shard {shard}");
            assert_eq!(back.counts, c);
            assert_eq!(back.missions, shard.range(missions.len()));
        }
        // A killed shard's temporary lies beside them and is not taken.
        std::fs::write(
            dir.join("round0-shard-0001-of-0001.bin.tmp-4194304999"),
            b"half",
        )
        .unwrap();
        let merged = merge_dataset_shards(&dir, "round0-").unwrap();
        let (data, c, shards) = (merged.data, merged.counts, merged.shards);
        assert_eq!(shards, n);
        // Bit for bit: the f64 buffers compare equal only if every value is the same.
        assert_eq!(data, whole, "{n} shards");
        assert_eq!(c, counts, "{n} shards");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

#[test]
fn missing_duplicate_foreign_and_damaged_shards_are_refused() {
    let dir = scratch("bad");
    let data =
        nn_infer::train::Dataset::new(vec![1.0, 2.0, 3.0, 4.0], vec![0.5, -0.5], 2, 1).unwrap();
    let counts = dual_loop::training::DataRound {
        samples: 3,
        labelled: 2,
        teacher_failures: 1,
        relaxed_labels: 1,
        loop_failures: 0,
        first_failure: Some("teacher: line one\nline \\two".into()),
    };
    let write = |name: &str, k: usize, n: usize, fp: u64| {
        write_shard_file(
            &dir.join(name),
            &ShardHeader {
                shard: Shard::new(k, n).unwrap(),
                fingerprint: fp,
                total_missions: n,
            },
            &data,
            &counts,
        )
        .unwrap();
    };
    write("a-shard-1.bin", 1, 4, 7);
    write("a-shard-3.bin", 3, 4, 7);
    // The message with a line break and a backslash survives the header.
    let back = read_dataset_shard(&dir.join("a-shard-1.bin")).unwrap();
    assert_eq!(back.counts, counts);
    // A shard written before the soft teacher has no `relaxed_labels` line: none relaxed.
    let bytes = std::fs::read(dir.join("a-shard-1.bin")).unwrap();
    let at = bytes
        .windows(17)
        .position(|w| w == b"relaxed_labels 1\n")
        .unwrap();
    let old: Vec<u8> = [&bytes[..at], &bytes[at + 17..]].concat();
    std::fs::write(dir.join("old-format.bin"), old).unwrap();
    let back = read_dataset_shard(&dir.join("old-format.bin")).unwrap();
    assert_eq!(back.data, data);
    assert_eq!(
        back.counts,
        dual_loop::training::DataRound {
            relaxed_labels: 0,
            ..counts.clone()
        }
    );
    std::fs::remove_file(dir.join("old-format.bin")).unwrap();
    match merge_dataset_shards(&dir, "a-") {
        Err(Error::Shard(ShardError::Missing { missing, count: 4 })) => {
            assert_eq!(missing, vec![2, 4])
        }
        other => panic!("{other:?}"),
    }
    // A copy of shard 3 under another name is a duplicate.
    write("a-shard-2.bin", 2, 4, 7);
    write("a-shard-4.bin", 4, 4, 7);
    std::fs::copy(dir.join("a-shard-3.bin"), dir.join("a-shard-3-copy.bin")).unwrap();
    assert!(matches!(
        merge_dataset_shards(&dir, "a-"),
        Err(Error::Shard(ShardError::Duplicate {
            index: 3,
            times: 2,
            ..
        }))
    ));
    std::fs::remove_file(dir.join("a-shard-3-copy.bin")).unwrap();
    assert_eq!(merge_dataset_shards(&dir, "a-").unwrap().shards, 4);
    // A shard of another job (fingerprint) or another count.
    write("a-shard-4.bin", 4, 4, 8);
    assert!(matches!(
        merge_dataset_shards(&dir, "a-"),
        Err(Error::Shard(ShardError::Mismatch {
            what: "settings fingerprint",
            index: 4,
            ..
        }))
    ));
    write("a-shard-4.bin", 4, 5, 7);
    assert!(matches!(
        merge_dataset_shards(&dir, "a-"),
        Err(Error::Shard(ShardError::Mismatch {
            what: "shard count",
            ..
        }))
    ));
    write("a-shard-4.bin", 4, 4, 7);
    // Damage: truncated, one byte of data changed, another format.
    let path = dir.join("a-shard-4.bin");
    let good = std::fs::read(&path).unwrap();
    std::fs::write(&path, &good[..good.len() - 3]).unwrap();
    let e = read_dataset_shard(&path).unwrap_err();
    assert!(e.to_string().contains("truncated"), "{e}");
    let mut edited = good.clone();
    let last = edited.len() - 1;
    edited[last] ^= 1;
    std::fs::write(&path, &edited).unwrap();
    let e = read_dataset_shard(&path).unwrap_err();
    assert!(e.to_string().contains("checksum"), "{e}");
    std::fs::write(&path, b"index,outcome\n1,ok\n").unwrap();
    assert!(matches!(
        read_dataset_shard(&path),
        Err(Error::Shard(ShardError::Corrupt { .. }))
    ));
    // An empty folder.
    let empty = scratch("empty");
    assert!(matches!(
        merge_dataset_shards(&empty, "a-"),
        Err(Error::Shard(ShardError::Empty(_)))
    ));
    std::fs::remove_dir_all(&dir).unwrap();
    std::fs::remove_dir_all(&empty).unwrap();
}

/// The whole DAgger pipeline as a sharded job (every round's shards, then its merge,
/// through files) returns the network and report `train_outer_dnn` returns, bit for bit;
/// a round run before its student exists, or merged with a foreign student, is refused.
#[test]
fn a_sharded_dagger_job_trains_the_one_process_network() {
    use dual_loop::training::{DaggerSettings, DaggerStep, train_outer_dnn};
    let design = paper_design();
    let missions = HelixSampler {
        samples: 10,
        ..Default::default()
    }
    .missions(design.vehicle(), 4, 9);
    let settings = DaggerSettings {
        hidden_width: 8,
        hidden_layers: 2,
        rounds: 2,
        threads: 1,
        train: nn_infer::train::TrainSettings {
            epochs: 4,
            ..DaggerSettings::default().train
        },
        ..Default::default()
    };
    let (mlp, report) = train_outer_dnn(&design, &missions, &settings).unwrap();
    let dir = scratch("dagger");
    let job = Fingerprint::new().str("test dagger").finish();
    // Round 1 before round 0's merge: its student is not there yet.
    let e = DaggerJob {
        settings: &settings,
        dir: &dir,
        fingerprint: job,
    }
    .data_shard(&design, &missions, 1, Shard::new(1, 3).unwrap())
    .unwrap_err();
    assert!(e.to_string().contains("merge of round 0"), "{e}");
    let mut last = None;
    for round in 0..=2 {
        for k in [3, 1, 2] {
            let s = DaggerJob {
                settings: &settings,
                dir: &dir,
                fingerprint: job,
            }
            .data_shard(&design, &missions, round, Shard::new(k, 3).unwrap())
            .unwrap();
            assert!(!s.skipped);
        }
        // A re-run of a complete shard is skipped.
        let again = DaggerJob {
            settings: &settings,
            dir: &dir,
            fingerprint: job,
        }
        .data_shard(&design, &missions, round, Shard::new(2, 3).unwrap())
        .unwrap();
        assert!(again.skipped);
        last = Some(
            DaggerJob {
                settings: &settings,
                dir: &dir,
                fingerprint: job,
            }
            .merge(&design, missions.len(), round)
            .unwrap(),
        );
        if round < 2 {
            assert!(matches!(last, Some(DaggerStep::Student { round: r, .. }) if r == round + 1));
        }
    }
    match last {
        Some(DaggerStep::Trained { mlp: m, report: r }) => {
            assert!(
                m == mlp,
                "the sharded job's network differs from train_outer_dnn's"
            );
            assert_eq!(r, report);
        }
        other => panic!("{other:?}"),
    }
    // Round 2's shards were driven by round 2's student; replace that student and the
    // merge refuses them as another job's.
    let student2 = dual_loop::training::dagger_student_path(&dir, 2);
    std::fs::copy(dual_loop::training::dagger_student_path(&dir, 1), &student2).unwrap();
    let e = DaggerJob {
        settings: &settings,
        dir: &dir,
        fingerprint: job,
    }
    .merge(&design, missions.len(), 2)
    .unwrap_err();
    assert!(
        matches!(
            e,
            Error::Shard(ShardError::Mismatch {
                what: "settings fingerprint",
                ..
            })
        ),
        "{e}"
    );
    // A round beyond the settings' rounds.
    assert!(matches!(
        DaggerJob {
            settings: &settings,
            dir: &dir,
            fingerprint: job
        }
        .merge(&design, missions.len(), 3),
        Err(Error::InvalidSetting { field: "round", .. })
    ));
    std::fs::remove_dir_all(&dir).unwrap();
}
