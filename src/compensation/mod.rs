//! Online compensation of transmitter orientation (paper section 4). To be written.
