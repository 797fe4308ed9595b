//! `mmae convert`: any readable input written as the tool's own CSV, the record the other commands read.
use crate::io::out::{check_new_file, write_recording};
use crate::io::read_recording;
use crate::options::ConvertOptions;
use crate::pipeline::error::usage;
use crate::pipeline::input::{check_input_args, read_options};
use crate::pipeline::report;
use crate::Result;

pub fn convert(a: ConvertOptions) -> Result<()> {
    check_input_args(&a.input)?;
    if a.input.w_ref.is_some() {
        return Err(usage("--w-ref", "chooses the bias channel of a bank; convert writes the readings as they are").into());
    }
    check_new_file(&a.out, a.force)?;
    let path = a.input.file.display().to_string();
    let rec = read_recording(&path, &read_options(&a.input, a.quiet)?)?;
    write_recording(&a.out, &rec, !a.quiet)?;
    let span = rec.t[rec.len() - 1] - rec.t[0];
    report::print_table(
        "mmae convert",
        &[
            ("read".into(), rec.source.clone()),
            ("readings".into(), format!("{} over {span:.3} s, median interval {:.6} s", rec.len(), rec.dt())),
            ("written".into(), a.out.display().to_string()),
        ],
    );
    Ok(())
}
