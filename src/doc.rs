//! The crate's documentation pages: the measurement model, the file formats and the
//! command line, and a guide from a dataset to a compensated network. They ship with the
//! crate (the files in `docs/`); the rest of the documentation links into them.

pub mod model {
    #![doc = include_str!("../docs/model.md")]
}

pub mod formats {
    #![doc = include_str!("../docs/formats.md")]
}

pub mod guide {
    #![doc = include_str!("../docs/guide.md")]
}
