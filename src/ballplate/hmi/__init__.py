"""The live dashboard (§IV-F, Fig. 23): a real-time simulation served to the browser."""
