#![cfg(feature = "train")]
//! Sharded data generation (issue #27): shard data sets written to files and merged are
//! exactly the data set and counts of one process, whatever the shard count; a missing,
//! duplicated, foreign or damaged shard is refused by name.

use dual_loop::shard::{Fingerprint, Shard, ShardError};
use dual_loop::training::{
    generate_dataset_counted, generate_dataset_shard, merge_dataset_shards, read_dataset_shard,
    write_dataset_shard,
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

#[test]
fn merged_shards_are_the_one_process_data_set() {
    let design = DualLoopDesign::new(
        Rov5Dof::paper(),
        ThrusterLayout::paper(),
        DualLoopSettings::paper(),
    )
    .unwrap();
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
            let (data, c) = generate_dataset_shard(&design, &missions, shard, 1, None).unwrap();
            let path = dir.join(format!("round0-{}.bin", shard.file_stem()));
            write_dataset_shard(&path, shard, fp, missions.len(), &data, &c).unwrap();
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
        let (data, c, shards) = merge_dataset_shards(&dir, "round0-").unwrap();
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
        loop_failures: 0,
        first_failure: Some("teacher: line one\nline \\two".into()),
    };
    let write = |name: &str, k: usize, n: usize, fp: u64| {
        write_dataset_shard(
            &dir.join(name),
            Shard::new(k, n).unwrap(),
            fp,
            n,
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
    assert_eq!(merge_dataset_shards(&dir, "a-").unwrap().2, 4);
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
