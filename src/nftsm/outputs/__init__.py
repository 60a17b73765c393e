"""What is made from results: figures, animations, HTML reports, MCAP exports and the generated
docs references. Every function here reads a :class:`~nftsm.result.Result` (or a folder of one)
and never simulates."""
