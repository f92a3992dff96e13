"""topolog's channels in a log: the topic list, schemas and encoders, writing and reading back."""
