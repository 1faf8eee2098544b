"""What every model family's envs share: the Gymnasium contract's checks, backends and threads, compiling,
drawing, actions, commands, the reward's bound, and the family record itself."""
