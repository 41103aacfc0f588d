"""Signal processing: band RMS and weighting, order tracking, TSA, envelope, indicators."""
