package com.kuka.roboticsAPI.motionModel.controlModeModel;

import com.kuka.roboticsAPI.geometricModel.CartDOF;

/** Stub: KST createCartImp: {@code new CartesianImpedanceControlMode()},
 * {@code parametrize(CartDOF.TRANSL).setStiffness(k)}, {@code setNullSpaceStiffness(kn)},
 * {@code setMaxPathDeviation(6 × mm/rad)}. */
public class CartesianImpedanceControlMode implements IMotionControlMode {
    public CartesianImpedanceControlMode() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public CartImpParameters parametrize(CartDOF dof) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public CartesianImpedanceControlMode setNullSpaceStiffness(double k) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public CartesianImpedanceControlMode setMaxPathDeviation(double x, double y, double z, double a, double b,
            double c) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    /** [verify] the name of the per-axis parameter type; setStiffness as KST uses it, setDamping (Lehr's ratio) [verify]. */
    public interface CartImpParameters {
        CartImpParameters setStiffness(double k);

        CartImpParameters setDamping(double zeta);
    }
}
