"""``birdie audit``: an independent safety audit of a recorded WAM driver stream
(:mod:`.report`), sharing no code with the safety filter it audits."""
