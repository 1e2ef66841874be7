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
