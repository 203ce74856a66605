//! Receiver positioning from several transmitters (the calculation engine). To be written.
