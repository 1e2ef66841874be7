//! The hostile-file campaign (issue #28): every mutated file ends in a counted outcome,
//! none of them a defect, and file i is the same file whatever else runs.

use rov_paper::hostile::{FileOutcome, run_file, run_files, summarise};

#[test]
fn hostile_files_end_in_named_outcomes_and_replay_by_index() {
    let results = run_files(2028, 300, 2).unwrap();
    let summary = summarise(&results);
    assert_eq!(summary.files, 300);
    assert!(summary.defects.is_empty(), "{summary}");
    let count = |class: &str| {
        summary
            .counts
            .iter()
            .find(|c| c.0 == class)
            .map(|c| c.1)
            .unwrap()
    };
    // Every kind of outcome a user can meet occurs: files that fly, refusals at reading
    // and at design naming the field.
    assert!(count("accepted and tracked") > 0, "{summary}");
    assert!(
        count("refused when read, naming the field") > 0,
        "{summary}"
    );
    assert!(
        count("refused by the design, naming the field") > 0,
        "{summary}"
    );
    assert_eq!(
        summary.counts.iter().map(|c| c.1).sum::<usize>(),
        300,
        "one outcome per file"
    );
    for r in &results {
        if let FileOutcome::RefusedAtRead { field } | FileOutcome::RefusedAtDesign { field } =
            &r.outcome
        {
            assert!(!field.is_empty());
        }
    }
    // Replay: file 17 alone is the file 17 of the campaign.
    let again = run_file(2028, 17);
    assert_eq!(again.text, results[17].text);
    assert_eq!(again.mutations, results[17].mutations);
    assert_eq!(again.outcome.class(), results[17].outcome.class());
}

#[test]
fn a_missing_key_is_named_by_its_own_path() {
    // Before: serde named a missing key by its table, the root for `thrusters`, so the
    // refusal named no field.
    let text = rov_paper::hostile::PAPER_FILE;
    let start = text.find("[thrusters]").unwrap();
    let end = text[start..]
        .find("\n[controller")
        .map_or(text.len(), |e| start + e);
    let without = format!("{}{}", &text[..start], &text[end..]);
    let e = dual_loop::config::VehicleFile::from_toml(&without).unwrap_err();
    assert_eq!(e.field(), "thrusters", "{e}");
    // A key missing inside a table (controller keys take the paper's values instead).
    let no_mass = text.replacen("\nmass = ", "\n# mass = ", 1);
    let e = dual_loop::config::VehicleFile::from_toml(&no_mass).unwrap_err();
    assert_eq!(e.field(), "five_dof.mass", "{e}");
}
