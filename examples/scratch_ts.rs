//! scratch
fn main() {
    let v = rov_model::Rov5Dof::paper();
    let ts = rov_paper::controllers::single_loop_terminal_set(&v).unwrap();
    println!(
        "single: alpha_poly {:e} verified {:e} radius(pose) {:?}",
        ts.alpha_polytope,
        ts.alpha_verified,
        (0..5)
            .map(|i| (ts.alpha_verified / ts.p[(i, i)]).sqrt())
            .collect::<Vec<_>>()
    );
    println!(
        "K diag-ish {:?}",
        (0..5).map(|i| ts.k[(i, i)]).collect::<Vec<_>>()
    );
}
