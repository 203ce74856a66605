//! Builds the default transmitter and inclinometer and prints the scan angles of a few
//! points and the readings of a few attitudes.
//!
//! `cargo run --release --example quickstart`

use nalgebra::Vector3;
use wmps::frames::{Rotation, H, I};
use wmps::sensors::{FanTransmitter, Inclinometer, SweepModel, TiltSensorModel, ARCSEC};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let tx = FanTransmitter::typical();
    println!(
        "Typical transmitter (docs/model.md): two fans, σ_θ = {:.2}″",
        tx.sigma / ARCSEC
    );
    for (m, f) in tx.fan_planes().iter().enumerate() {
        let n = f.normal();
        println!(
            "  fan {}: n = ({:+.4}, {:+.4}, {:+.4}), d = {:+.4} m",
            m + 1,
            n.x,
            n.y,
            n.z,
            f.offset()
        );
    }
    println!("\n  point in T (m)               θ1 (rad)    θ2 (rad)");
    for p in [
        Vector3::new(5.0, 0.0, 0.0),
        Vector3::new(3.0, 4.0, 1.0),
        Vector3::new(-2.0, 6.0, -0.5),
        Vector3::new(-4.0, -4.0, 2.0),
    ] {
        let th = tx.scan_angles(&p)?;
        println!(
            "  ({:+5.1}, {:+5.1}, {:+5.1})          {:9.6}   {:9.6}",
            p.x, p.y, p.z, th[0], th[1]
        );
    }
    match tx.scan_angles(&Vector3::new(0.5, 0.0, 3.0)) {
        Ok(_) => {}
        Err(e) => println!("  (0.5, 0, 3): {e}"),
    }

    let inc = Inclinometer::default();
    println!(
        "\nTwo-axis inclinometer: range ±{:.1}°, σ = {:.1}″",
        inc.range.to_degrees(),
        inc.sigma / ARCSEC
    );
    println!("  attitude R_HI (roll, pitch, yaw)      α (″)       β (″)");
    for (r, p, y) in [
        (0.0f64, 0.0f64, 0.0f64),
        (100.0, 0.0, 0.0),
        (0.0, -250.0, 30.0),
        (400.0, 300.0, 90.0),
    ] {
        let att: Rotation<H, I> = Rotation::from_euler_zyx(r * ARCSEC, p * ARCSEC, y.to_radians());
        let reading = inc.predict(&att)?;
        println!(
            "  ({r:6.0}″, {p:6.0}″, {y:4.0}°)            {:9.2}   {:9.2}",
            reading.alpha / ARCSEC,
            reading.beta / ARCSEC
        );
    }
    Ok(())
}
