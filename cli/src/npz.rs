//! NumPy `.npz` files (a zip of `.npy` arrays, format 1.0), so data sets load with `numpy.load` directly.

use std::io::{Seek, Write};

use anyhow::Context;

/// One array of an `.npz` file: little-endian float32 values of `shape` (row-major), or a text scalar.
pub enum NpyArray<'a> {
    F32 { shape: Vec<usize>, values: &'a [f32] },
    F64Scalar(f64),
    I64Scalar(i64),
    Text(String),
}

impl NpyArray<'_> {
    /// The `.npy` bytes: magic, version 1.0, the header dict padded to a multiple of 64 bytes, the data.
    fn to_npy(&self) -> anyhow::Result<Vec<u8>> {
        let (descr, shape, data): (String, Vec<usize>, Vec<u8>) = match self {
            Self::F32 { shape, values } => {
                anyhow::ensure!(
                    shape.iter().product::<usize>() == values.len(),
                    "array of shape {shape:?} needs {} values",
                    values.len()
                );
                ("<f4".into(), shape.clone(), values.iter().flat_map(|v| v.to_le_bytes()).collect())
            }
            Self::F64Scalar(v) => ("<f8".into(), Vec::new(), v.to_le_bytes().to_vec()),
            Self::I64Scalar(v) => ("<i8".into(), Vec::new(), v.to_le_bytes().to_vec()),
            Self::Text(s) => (
                format!("<U{}", s.chars().count()),
                Vec::new(),
                s.chars().flat_map(|c| (c as u32).to_le_bytes()).collect(),
            ),
        };
        let dims: Vec<String> = shape.iter().map(usize::to_string).collect();
        let shape = match dims.len() {
            1 => format!("({},)", dims[0]),
            _ => format!("({})", dims.join(", ")),
        };
        let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
        let unpadded = 10 + header.len() + 1;
        header.push_str(&" ".repeat((64 - unpadded % 64) % 64));
        header.push('\n');
        let mut out = b"\x93NUMPY\x01\x00".to_vec();
        out.extend(u16::try_from(header.len()).context("npy header too long")?.to_le_bytes());
        out.extend(header.as_bytes());
        out.extend(data);
        Ok(out)
    }
}

/// Writes `arrays` (name, array) as a compressed `.npz` archive to `out`.
pub fn write_npz<W: Write + Seek>(out: W, arrays: &[(String, NpyArray<'_>)]) -> anyhow::Result<()> {
    let mut zip = zip::ZipWriter::new(out);
    let options = zip::write::FileOptions::default().compression_method(zip::CompressionMethod::Deflated);
    for (name, array) in arrays {
        zip.start_file(format!("{name}.npy"), options)?;
        zip.write_all(&array.to_npy()?)?;
    }
    zip.finish()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_headers_are_aligned_and_hold_the_shape() {
        let values = [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0];
        let bytes = NpyArray::F32 { shape: vec![3, 2], values: &values }.to_npy().unwrap();
        assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00");
        let header_len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!((10 + header_len) % 64, 0);
        let header = std::str::from_utf8(&bytes[10..10 + header_len]).unwrap();
        assert!(header.contains("'shape': (3, 2)") && header.ends_with('\n'));
        assert_eq!(bytes.len(), 10 + header_len + 6 * 4);
        assert_eq!(f32::from_le_bytes(bytes[10 + header_len..14 + header_len].try_into().unwrap()), 1.0);
        let one = NpyArray::F32 { shape: vec![2], values: &values[..2] }.to_npy().unwrap();
        assert!(std::str::from_utf8(&one[10..74]).unwrap().contains("'shape': (2,)"));
    }
}
