"""The physical sub-models, one a module: geometry and kinematics, air properties, mass flows,
heat transfer, the chambers' balances, the vane-slot contact, friction and load torques, and
the rotational dynamics. They depend on nothing above them (only on ``rvmodel._jit``); the
compiled kernel (``rvmodel.numerics``) assembles them."""
