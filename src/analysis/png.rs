//! A minimal PNG writer for 8-bit RGB images. The image data is deflated by
//! `flate2` (its pure-Rust zlib-rs backend, already built for polars' Parquet
//! reader), at a fixed level, so the bytes depend only on the image and the
//! locked crate versions.
//!
//! Formats: PNG, W3C Recommendation "Portable Network Graphics (PNG)
//! Specification (Second Edition)" (2003), ISO/IEC 15948:2004 (signature,
//! IHDR/IDAT/IEND chunks, filter type 0 per scanline, CRC-32 over chunk type
//! and data); zlib, P. Deutsch & J.-L. Gailly, RFC 1950 (1996) (CMF/FLG header,
//! Adler-32 trailer); deflate, P. Deutsch, RFC 1951 (1996).

/// CRC-32 (ISO 3309 / ITU-T V.42 polynomial 0xEDB88320, reflected), as PNG uses.
pub fn crc32(bytes: &[u8]) -> u32 {
    let mut table = [0u32; 256];
    for (n, t) in table.iter_mut().enumerate() {
        let mut c = n as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
        }
        *t = c;
    }
    !bytes.iter().fold(!0u32, |c, &b| table[((c ^ b as u32) & 0xFF) as usize] ^ (c >> 8))
}

/// Adler-32 checksum of RFC 1950 §8.
pub fn adler32(bytes: &[u8]) -> u32 {
    const MOD: u32 = 65_521;
    let (mut a, mut b) = (1u32, 0u32);
    for chunk in bytes.chunks(5552) {
        for &x in chunk {
            a += x as u32;
            b += a;
        }
        a %= MOD;
        b %= MOD;
    }
    (b << 16) | a
}

fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
    out.extend_from_slice(&(data.len() as u32).to_be_bytes());
    let start = out.len();
    out.extend_from_slice(kind);
    out.extend_from_slice(data);
    let crc = crc32(&out[start..]);
    out.extend_from_slice(&crc.to_be_bytes());
}

/// The zlib stream of `raw`, deflated at level 6 (zlib's default trade-off).
fn zlib(raw: &[u8]) -> Vec<u8> {
    use std::io::Write;
    let mut z = flate2::write::ZlibEncoder::new(Vec::with_capacity(raw.len() / 4), flate2::Compression::new(6));
    // Writing into a Vec cannot fail.
    z.write_all(raw).expect("deflate into memory");
    z.finish().expect("deflate into memory")
}

/// The PNG file of a `width` × `height` 8-bit RGB image, rows top to bottom,
/// `rgb.len() == 3 · width · height`. `None` when the sizes disagree or a
/// dimension is zero.
pub fn encode_rgb8(width: u32, height: u32, rgb: &[u8]) -> Option<Vec<u8>> {
    let row = 3 * width as usize;
    if width == 0 || height == 0 || rgb.len() != row * height as usize {
        return None;
    }
    let mut out = vec![0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A];
    let mut ihdr = Vec::with_capacity(13);
    ihdr.extend_from_slice(&width.to_be_bytes());
    ihdr.extend_from_slice(&height.to_be_bytes());
    ihdr.extend_from_slice(&[8, 2, 0, 0, 0]); // depth 8, colour type 2 (RGB), deflate, filter 0, no interlace
    chunk(&mut out, b"IHDR", &ihdr);
    let mut raw = Vec::with_capacity((row + 1) * height as usize);
    for r in rgb.chunks(row) {
        raw.push(0); // filter type None
        raw.extend_from_slice(r);
    }
    chunk(&mut out, b"IDAT", &zlib(&raw));
    chunk(&mut out, b"IEND", &[]);
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Check values published with the algorithms: CRC-32 of "123456789" is
    /// 0xCBF43926 (the "check" value of the CRC-32/ISO-HDLC catalogue entry);
    /// Adler-32 of "Wikipedia" is 0x11E60398.
    #[test]
    fn checksums_match_their_published_check_values() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(adler32(b"Wikipedia"), 0x11E6_0398);
        // The IEND chunk's CRC is the same in every PNG file: 0xAE426082.
        assert_eq!(crc32(b"IEND"), 0xAE42_6082);
    }

    /// Structure: signature, IHDR with the size, IDAT whose zlib stream
    /// inflates to the filtered rows with the Adler-32 of RFC 1950 (computed
    /// here, independently of the encoder) as its trailer, IEND last; a
    /// compressible image is compressed; bad sizes are refused.
    #[test]
    fn encodes_a_readable_structure() {
        use std::io::Read;
        let (w, h) = (300u32, 250u32);
        let rgb: Vec<u8> = (0..3 * w * h).map(|i| ((i / 3 / w) % 7 * 30) as u8).collect();
        let png = encode_rgb8(w, h, &rgb).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        assert_eq!(&png[12..16], b"IHDR");
        assert_eq!(u32::from_be_bytes(png[16..20].try_into().unwrap()), w);
        assert_eq!(u32::from_be_bytes(png[20..24].try_into().unwrap()), h);
        assert_eq!(&png[png.len() - 8..png.len() - 4], b"IEND");
        let idat_len = u32::from_be_bytes(png[33..37].try_into().unwrap()) as usize;
        assert_eq!(&png[37..41], b"IDAT");
        let z = &png[41..41 + idat_len];
        assert_eq!((z[0] as u32 * 256 + z[1] as u32) % 31, 0);
        let mut raw = Vec::new();
        flate2::read::ZlibDecoder::new(z).read_to_end(&mut raw).unwrap();
        assert_eq!(raw.len(), (3 * w as usize + 1) * h as usize);
        assert_eq!(&raw[1..1 + 3 * w as usize], &rgb[..3 * w as usize]);
        assert_eq!(u32::from_be_bytes(z[z.len() - 4..].try_into().unwrap()), adler32(&raw));
        assert!(png.len() < rgb.len() / 20, "{} bytes for {} of pixels", png.len(), rgb.len());
        assert!(encode_rgb8(0, 1, &[]).is_none());
        assert!(encode_rgb8(2, 2, &[0; 5]).is_none());
    }
}
