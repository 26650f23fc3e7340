"""Finger gaiting (issue 17): releasing a contact, moving its finger through free space, placing it again."""
