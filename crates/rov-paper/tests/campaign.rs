//! A bounded randomised campaign (the example `campaign` runs thousands): no mission
//! panics, every implausible input is rejected with a typed error, every stopped run keeps
//! its trace, and the figures do not depend on the thread count.

use rov_paper::campaign::{CampaignSettings, MissionOutcome, run_campaign, run_mission};

#[test]
fn a_bounded_campaign_finds_no_panic_and_rejects_every_implausible_input() {
    let settings = CampaignSettings {
        missions: 48,
        samples: 16,
        seed: 7,
        threads: 2,
        // Half the missions carry an implausible input, so that every kind is drawn.
        implausible_fraction: 0.5,
        offset_free: false,
    };
    let report = run_campaign(settings, &|_| {}).unwrap();
    assert_eq!(report.missions.len(), 48);
    // campaign.csv parses back with the header's 15 fields on every row, the labels with
    // commas (e.g. "ill-conditioned inertia (I_y 1e-6, no added inertia)") intact.
    let csv = report.csv().unwrap();
    let mut reader = csv::ReaderBuilder::new().from_reader(csv.as_bytes());
    assert_eq!(reader.headers().unwrap().len(), 15);
    let rows: Vec<csv::StringRecord> = reader.records().map(|r| r.unwrap()).collect();
    assert_eq!(rows.len(), 48);
    for (row, (d, _)) in rows.iter().zip(&report.missions) {
        assert_eq!(row.len(), 15, "{row:?}");
        assert_eq!(&row[0], d.index.to_string());
        assert_eq!(&row[1], d.implausible.unwrap_or(""));
    }
    assert!(
        report
            .missions
            .iter()
            .any(|(d, _)| d.implausible.is_some_and(|l| l.contains(','))),
        "the test draws a label with a comma"
    );
    assert_eq!(report.panics(), 0, "{:?}", report.missions);
    assert!(
        report.implausible_accepted().is_empty(),
        "{:?}",
        report.implausible_accepted()
    );
    assert_eq!(
        report.completed() + report.rejected() + report.stopped(),
        48
    );
    assert!(report.rejected() >= 15, "{}", report.markdown());
    assert!(report.completed() >= 15, "{}", report.markdown());
    for (d, o) in &report.missions {
        match o {
            MissionOutcome::Rejected { message, .. } => assert!(!message.is_empty()),
            MissionOutcome::Completed {
                samples_kept,
                final_error,
                max_error,
                ..
            } => {
                assert_eq!(*samples_kept, 16, "#{}", d.index);
                assert!(final_error.is_finite() && max_error >= final_error);
            }
            MissionOutcome::Stopped { samples_kept, .. } => {
                assert!(*samples_kept < 16, "#{}", d.index)
            }
            MissionOutcome::Panicked { message } => panic!("#{}: {message}", d.index),
        }
    }
    // The report counts panics (none).
    let md = report.markdown();
    assert!(md.contains("| panicked | 0 |"), "{md}");
    // A mission replays alone, bit for bit, whatever the thread count was.
    let dnn = rov_paper::dnn::committed_network().unwrap();
    for i in [0, 17, 31] {
        assert_eq!(run_mission(&settings, i, &dnn), report.missions[i]);
    }
}

/// Issue #27: the shards of a campaign, written to files and merged, are the one-process
/// campaign byte for byte (campaign.csv and the report), for 1, 3 and 8 shards; a shard
/// whose output is complete is skipped on a re-run; a missing, damaged or foreign shard is
/// refused by name. (The same with separate processes and a killed shard: .ci/shards.sh.)
#[test]
fn merged_shards_are_the_one_process_campaign() {
    use dual_loop::shard::Shard;
    use rov_paper::campaign::{merge_campaign, run_campaign_shard};
    let settings = CampaignSettings {
        missions: 30,
        samples: 10,
        seed: 11,
        threads: 2,
        implausible_fraction: 0.3,
        offset_free: false,
    };
    // The offset-free loop's shards merge to its one-process run too, and a shard of it
    // is not the paper loop's.
    let of = CampaignSettings {
        offset_free: true,
        ..settings
    };
    let of_one = run_campaign(of, &|_| {}).unwrap();
    assert!(of_one.markdown().contains("offset-free"));
    let of_dir = std::env::temp_dir().join(format!("rp-campaign-of-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&of_dir);
    for k in 1..=3 {
        run_campaign_shard(of, Shard::new(k, 3).unwrap(), &of_dir, &|_| {}).unwrap();
    }
    let (of_summary, _) = merge_campaign(&of_dir, &of_dir.join("campaign.csv")).unwrap();
    assert_eq!(of_summary, of_one.summary());
    assert_eq!(
        std::fs::read_to_string(of_dir.join("campaign.csv")).unwrap(),
        of_one.csv().unwrap()
    );
    let e = run_campaign_shard(settings, Shard::new(1, 3).unwrap(), &of_dir, &|_| {}).unwrap_err();
    assert!(e.to_string().contains("another campaign"), "{e}");
    let _ = std::fs::remove_dir_all(&of_dir);
    let one = run_campaign(settings, &|_| {}).unwrap();
    let (csv, md) = (one.csv().unwrap(), one.markdown());
    let root = std::env::temp_dir().join(format!("rp-campaign-shards-{}", std::process::id()));
    for n in [1usize, 3, 8] {
        let dir = root.join(format!("n{n}"));
        let _ = std::fs::remove_dir_all(&dir);
        for k in (1..=n).rev() {
            let s = run_campaign_shard(settings, Shard::new(k, n).unwrap(), &dir, &|_| {}).unwrap();
            assert!(!s.skipped);
            assert_eq!(
                s.summary.missions,
                Shard::new(k, n).unwrap().range(30).len()
            );
        }
        let out = dir.join("campaign.csv");
        let (summary, shards) = merge_campaign(&dir, &out).unwrap();
        assert_eq!(shards, n);
        assert_eq!(std::fs::read_to_string(&out).unwrap(), csv, "{n} shards");
        assert_eq!(summary.markdown(), md, "{n} shards");
        assert_eq!(summary, one.summary(), "{n} shards");
    }
    // Re-run of a complete shard: skipped, same summary.
    let dir = root.join("n3");
    let again = run_campaign_shard(settings, Shard::new(2, 3).unwrap(), &dir, &|_| {}).unwrap();
    assert!(again.skipped);
    // A shard killed half-way leaves a temporary and no summary: the merge names it.
    let summary2 = dir.join("shard-0002-of-0003.summary.toml");
    let kept = std::fs::read(&summary2).unwrap();
    std::fs::remove_file(&summary2).unwrap();
    std::fs::write(dir.join("shard-0002-of-0003.csv.tmp-4194304999"), b"index,").unwrap();
    let e = merge_campaign(&dir, &dir.join("x.csv")).unwrap_err();
    assert!(e.to_string().contains("missing shard 2 of 3"), "{e}");
    // Its re-run completes it and clears the temporary.
    let s = run_campaign_shard(settings, Shard::new(2, 3).unwrap(), &dir, &|_| {}).unwrap();
    assert!(!s.skipped);
    assert_eq!(std::fs::read(&summary2).unwrap(), kept);
    assert!(!dir.join("shard-0002-of-0003.csv.tmp-4194304999").exists());
    // A damaged rows file is refused by the merge (and re-run by the shard).
    let rows = dir.join("shard-0003-of-0003.csv");
    let good = std::fs::read(&rows).unwrap();
    let mut bad = good.clone();
    bad.truncate(good.len() - 10);
    std::fs::write(&rows, &bad).unwrap();
    let e = merge_campaign(&dir, &dir.join("x.csv")).unwrap_err();
    assert!(e.to_string().contains("damaged"), "{e}");
    let s = run_campaign_shard(settings, Shard::new(3, 3).unwrap(), &dir, &|_| {}).unwrap();
    assert!(!s.skipped);
    assert_eq!(std::fs::read(&rows).unwrap(), good);
    // So is a damaged final-errors file (the percentiles come from it).
    let errors = dir.join("shard-0001-of-0003.errors");
    let good = std::fs::read(&errors).unwrap();
    let mut bad = good.clone();
    bad[3] ^= 0x40;
    std::fs::write(&errors, &bad).unwrap();
    let e = merge_campaign(&dir, &dir.join("x.csv")).unwrap_err();
    assert!(e.to_string().contains("damaged"), "{e}");
    std::fs::write(&errors, &good).unwrap();
    assert_eq!(
        merge_campaign(&dir, &dir.join("x.csv")).unwrap().0,
        one.summary()
    );
    // A shard of another campaign in the folder: the merge and the shard refuse it.
    let other = CampaignSettings {
        seed: 12,
        ..settings
    };
    let odir = root.join("other");
    run_campaign_shard(other, Shard::new(1, 3).unwrap(), &odir, &|_| {}).unwrap();
    std::fs::copy(
        odir.join("shard-0001-of-0003.summary.toml"),
        dir.join("shard-0001-of-0003.summary.toml"),
    )
    .unwrap();
    let e = merge_campaign(&dir, &dir.join("x.csv")).unwrap_err();
    assert!(e.to_string().contains("not from one job"), "{e}");
    let e = run_campaign_shard(settings, Shard::new(1, 3).unwrap(), &dir, &|_| {}).unwrap_err();
    assert!(e.to_string().contains("another campaign"), "{e}");
    // A copy of a shard's summary under another name: a duplicate, named.
    let dir8 = root.join("n8");
    std::fs::copy(
        dir8.join("shard-0005-of-0008.summary.toml"),
        dir8.join("shard-0005-of-0008 (copy).summary.toml"),
    )
    .unwrap();
    let e = merge_campaign(&dir8, &dir8.join("x.csv")).unwrap_err();
    assert!(
        e.to_string().contains("shard 5 of 8 is present 2 times"),
        "{e}"
    );
    std::fs::remove_dir_all(&root).unwrap();
}
