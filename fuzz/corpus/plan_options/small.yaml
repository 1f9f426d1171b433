method: exact
vote_targets: 16
stance: { rule: contact }
