"""Real RGB-D recordings as pairs for the depth network: sources, the camera mapping, and their evaluation.

A source is typed as ``[KIND:]PATH[,KEY=VALUE]...`` (:mod:`~models.depth.real.spec`), e.g.
``tum:data/office,scale=1000,intrinsics=615,615,319.5,239.5``; kinds (:data:`~models.depth.real.kinds.KINDS`):
``tum`` (:mod:`~models.depth.real.tum`), ``pairs`` (:mod:`~models.depth.real.pairs`) and ``bag`` (a ROS 1 / 2
bag, :mod:`~models.depth.real.bag`). Every source yields :class:`~models.depth.real.source.RealPair` (RGB,
metres with a validity mask, intrinsics), which :func:`~models.depth.real.mapping.network_pair` turns into
the network's square input as the simulated export stores it. :mod:`~models.depth.real.split` splits a
recording by time, by order or by recording (never by random frame), and
:mod:`~models.depth.real.training_pairs` turns a split's training part into what ``train depth --finetune
--real`` trains on, with :mod:`~models.depth.real.augment`'s copies of each pair (``--real-augment``).
"""
