% A flexdesign ROM in Simscape Multibody's Reduced Order Flexible Solid block.
%
%   flexdesign rom geometry/bridge_lever_notch.toml --out lever.mat --modes 8
%   (then, in MATLAB)  run examples/simscape_rom.m  (with romFile set below)
%
% The .mat file holds the second-order model: `stiffness` (K) and `mass` (M) over the ROM's coordinates
% (`interface_names`: each reference point's free DOFs, "output.x" ... "output.rz", in the point's own
% axes, and a port's displacement "input_right.x"; then the fixed-interface modal amplitudes), `origins`
% (one row per reference point, m, in the part's frame) and `axes` (each point's local x, y, z axes as the
% rows of a 3x3, in the part's frame).  The block wants, per interface frame, six DOFs (three translations,
% three rotations) expressed in the block's common reference frame, frame after frame, then the modes; this
% script builds that ordering (every frame must have all six DOFs free: a point with held DOFs is a support,
% not an interface - reduce without holding it, or weld it to the world in Simulink), rotates each frame's
% DOFs from its local axes into the common frame, and gives each frame's orientation as a quaternion.
%
% Written against the block's documentation (ROM data: frame origins and quaternions, symmetric stiffness
% and mass matrices); flexdesign's own tests check the .mat contents, not a MATLAB run.

romFile = 'lever.mat';
rom = load(romFile);
names = cellstr(rom.interface_names);
frames = cellstr(rom.frame_names);
dofs = {'x', 'y', 'z', 'rx', 'ry', 'rz'};
nFrames = numel(frames);
nInterface = numel(names);
nModes = size(rom.stiffness, 1) - nInterface;

% the ROM's coordinates in frame-major order, six DOFs per frame, then the modes
order = zeros(1, 6 * nFrames);
for f = 1:nFrames
    for d = 1:6
        k = find(strcmp(names, [frames{f} '.' dofs{d}]));
        if isempty(k)
            error('frame %s has no free DOF %s: it is held in the ROM, so it cannot be an interface frame', ...
                  frames{f}, dofs{d});
        end
        order(6 * (f - 1) + d) = k;
    end
end
order = [order, nInterface + (1:nModes)];

% each frame's DOFs from its local axes into the common frame: u_common = A' u_local (A's rows: the axes)
R = eye(6 * nFrames + nModes);
quaternions = zeros(nFrames, 4);
for f = 1:nFrames
    A = squeeze(rom.axes(f, :, :));
    block = 6 * (f - 1) + (1:6);
    R(block, block) = blkdiag(A', A');
    quaternions(f, :) = rotm2quat(A');  % the frame's orientation in the common frame
end
K = R * rom.stiffness(order, order) * R';
M = R * rom.mass(order, order) * R';
K = (K + K') / 2;
M = (M + M') / 2;

% the block's ROM data (Reduced Order Flexible Solid: Interface Frames, Stiffness Matrix, Mass Matrix)
frameOrigins = rom.origins;      % m, one row per interface frame
frameQuaternions = quaternions;  % one row per interface frame
stiffnessMatrix = K;             % N/m, N*m/rad (interface), modal stiffness omega^2 (modes)
massMatrix = M;                  % kg, kg*m^2 (interface), 1 (modes)
fprintf('%s: %d interface frames, %d modes, %d coordinates\n', romFile, nFrames, nModes, size(K, 1));
% In the block dialog: Origins = frameOrigins, Orientations = frameQuaternions, Stiffness Matrix =
% stiffnessMatrix, Mass Matrix = massMatrix; Damping: uniform modal damping (flexdesign's ROM used the
% ratio in rom.info: damping_ratio), or proportional with the Rayleigh alpha and beta if the ROM had them.
