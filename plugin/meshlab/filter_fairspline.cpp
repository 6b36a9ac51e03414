/****************************************************************************
* fairspline: MeshLab bridge plugin. GPL-3.0-or-later.                       *
* See filter_fairspline.h. The numeric work is done by the Python engine     *
* (fairspline_bridge.h runs it); this file only translates: the catalogue -> *
* filters and parameters, parameters -> JSON, the engine's layers -> new     *
* document layers, its report -> log lines and the filter's output values.   *
****************************************************************************/
#include "filter_fairspline.h"
#include "fairspline_bridge.h"
#include "fairspline_catalogue.h"

#include <QApplication>
#include <QCoreApplication>
#include <QDockWidget>
#include <QJsonArray>
#include <QJsonDocument>
#include <QJsonObject>
#include <QJsonValue>
#include <QLayout>
#include <QScreen>
#include <QScrollArea>
#include <QScrollBar>
#include <QTimer>

#include <charconv>
#include <climits>
#include <cstdio>
#include <ext/stdio_sync_filebuf.h>
#include <iostream>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <vcg/complex/append.h>

namespace cat = fairspline_catalogue;

using fairspline::BridgeResult;
using fairspline::Failure;
using fscompat::FilterBase;

namespace {

std::mutex lastReportMutex;
std::string lastReport;

void setLastReport(const QJsonObject &o)
{
	std::lock_guard<std::mutex> lock(lastReportMutex);
	lastReport = QJsonDocument(o).toJson(QJsonDocument::Compact).toStdString();
}

int classBit(const char *name)
{
#define FS_CLASS(c) if (qstrcmp(name, #c) == 0) return FilterBase::c;
	FS_CLASS(Selection) FS_CLASS(Cleaning) FS_CLASS(Remeshing) FS_CLASS(FaceColoring)
	FS_CLASS(VertexColoring) FS_CLASS(MeshColoring) FS_CLASS(MeshCreation) FS_CLASS(Smoothing)
	FS_CLASS(Quality) FS_CLASS(Layer) FS_CLASS(RasterLayer) FS_CLASS(Normal) FS_CLASS(Sampling)
	FS_CLASS(Texture) FS_CLASS(RangeMap) FS_CLASS(PointSet) FS_CLASS(Measure) FS_CLASS(Polygonal)
	FS_CLASS(Camera)
#undef FS_CLASS
	return FilterBase::Generic;
}

int filterClasses(const cat::Filter *f)
{
	int c = 0;
	for (int i = 0; f && i < f->nClasses; ++i)
		c |= classBit(f->classes[i]);
	// our colours are on the new layers: where the host would recolour the input for these classes,
	// the plugin does not claim them
	if (fscompat::COLOURING_CLASS_RECOLOURS_INPUT)
		c &= ~(FilterBase::VertexColoring | FilterBase::FaceColoring | FilterBase::MeshColoring);
	return c;
}

const cat::Filter *catalogueFilter(int id)
{
	return (id >= 0 && id < cat::nFilters) ? &cat::filters[id] : nullptr;
}

QStringList choices(const cat::Param &p)
{
	QStringList values;
	for (int k = 0; k < p.nChoices; ++k)
		values << QString::fromUtf8(p.choices[k]);
	return values;
}

/** The dialog's (and FilterScript's) parameters; lengths range over the layer's bounding-box diagonal.
 *  MeshLab 2025.07 folds the catalogue's advanced ones under its "show advanced parameters" button, so
 *  the dialog fits a 1280 x 800 screen; 2020.09's dialog has no such button (see fitDialogToScreen). */
void addParameters(const cat::Filter &f, RichParameterList &par, const MeshModel &m)
{
#if FAIRSPLINE_MESHLAB_API >= 2022
#define FAIRSPLINE_ADVANCED , p.advanced
#else
#define FAIRSPLINE_ADVANCED
#endif
	const double diag = m.cm.bbox.IsNull() ? 0.0 : double(m.cm.bbox.Diag());
	const double span = diag > 0 ? diag : 1.0;  // an empty layer still gets a usable percentage
	for (int i = 0; i < f.nParams; ++i) {
		const cat::Param &p = f.params[i];
		const QString name = QString::fromUtf8(p.name);
		const QString desc = QString::fromUtf8(p.description);
		const QString tip = QString::fromUtf8(p.tooltip);
		switch (p.type) {
		case cat::P_BOOL: par.addParam(RichBool(name, p.defaultNumber != 0, desc, tip FAIRSPLINE_ADVANCED)); break;
		case cat::P_INT: par.addParam(RichInt(name, int(p.defaultNumber), desc, tip FAIRSPLINE_ADVANCED)); break;
		case cat::P_FLOAT: par.addParam(RichFloat(name, p.defaultNumber, desc, tip FAIRSPLINE_ADVANCED)); break;
		case cat::P_ENUM:
			par.addParam(RichEnum(name, int(p.defaultNumber), choices(p), desc, tip FAIRSPLINE_ADVANCED));
			break;
		case cat::P_LENGTH:
			par.addParam(fscompat::RichLength(name, p.defaultNumber, 0, span, desc, tip FAIRSPLINE_ADVANCED));
			break;
		case cat::P_PATH:
			par.addParam(fscompat::RichOutputFile(name, QString(), QString::fromUtf8(p.choices[0]), desc,
			                                      tip FAIRSPLINE_ADVANCED));
			break;
		}
	}
#undef FAIRSPLINE_ADVANCED
}

/** A MeshLab float (single precision in the dialog, FilterScripts and pymeshlab's conversion) as
 *  the decimal the user typed: the shortest decimal that rounds to that float, read as a double.
 *  So alpha=0.01 reaches the engine as 0.01, as from the CLI, not as 0.009999999776. */
double userFloat(double v)
{
	const float f = float(v);
	char buf[64];
	const auto r = std::to_chars(buf, buf + sizeof buf, f);
	double d = v;
	std::from_chars(buf, r.ptr, d);
	return d;
}

/** The parameters as the JSON object the bridge reads ({name: value}). */
bool parametersToJson(const cat::Filter &f, const RichParameterList &par, QJsonObject &out, QString &error)
{
	for (int i = 0; i < f.nParams; ++i) {
		const cat::Param &p = f.params[i];
		const QString name = QString::fromUtf8(p.name);
		if (!par.hasParameter(name)) {
			error = QString("parameter '%1' is missing").arg(name);
			return false;
		}
		switch (p.type) {
		case cat::P_BOOL: out[name] = par.getBool(name); break;
		case cat::P_INT: out[name] = par.getInt(name); break;
		case cat::P_FLOAT:
		case cat::P_LENGTH: out[name] = userFloat(par.getFloat(name)); break;  // RichFloat or RichAbsPerc
		case cat::P_PATH: out[name] = par.getSaveFileName(name); break;  // empty: no file
		case cat::P_ENUM: {
			int k = par.getEnum(name);
			if (k < 0 || k >= p.nChoices) {
				error = QString("parameter '%1' is choice %2; choose 0 to %3 (%4)")
				            .arg(name).arg(k).arg(p.nChoices - 1).arg(choices(p).join(", "));
				return false;
			}
			out[name] = QString::fromUtf8(p.choices[k]);
			break;
		}
		}
	}
	return true;
}

MeshModel *newLayer(MeshDocument &md, const QString &name)
{
	return md.addNewMesh("", name, true);
}

/** Adds the result layers to the document, in the report's order, and makes the first current.
 *  All or nothing: a failure removes what was added and restores the current layer. Returns the ids. */
std::vector<int> addLayers(MeshDocument &md, BridgeResult &r)
{
	const int before = md.mm() ? md.mm()->id() : -1;
	std::vector<MeshModel *> added;
	try {
		for (BridgeResult::Layer &layer : r.layers) {
			MeshModel *mm = newLayer(md, layer.name);
			added.push_back(mm);
			const int mask = layer.mask | vcg::tri::io::Mask::IOM_VERTCOLOR | vcg::tri::io::Mask::IOM_VERTQUALITY;
			fscompat::enableComponents(*mm, mask);
			vcg::tri::Append<CMeshO, CMeshO>::MeshCopy(mm->cm, *layer.mesh, false, true);
			// MeshCopy keeps the vertex order of a compact mesh; attributes are copied by index, as
			// MeshLab's own (Scalarm) per-vertex attributes, which pymeshlab and the GUI list
			for (const std::string &a : layer.attributes) {
				auto src = vcg::tri::Allocator<CMeshO>::FindPerVertexAttribute<float>(*layer.mesh, a);
				if (!vcg::tri::Allocator<CMeshO>::IsValidHandle(*layer.mesh, src) || mm->cm.vn != layer.mesh->vn)
					continue;
				auto dst = vcg::tri::Allocator<CMeshO>::GetPerVertexAttribute<Scalarm>(mm->cm, a);
				for (size_t i = 0; i < mm->cm.vert.size(); ++i)
					dst[i] = Scalarm(src[i]);
			}
			fscompat::updateBoxAndNormals(*mm);
			r.log << QString("fairspline: added layer '%1' (%2 vertices, %3 faces, %4 edges)")
			             .arg(layer.name).arg(mm->cm.vn).arg(mm->cm.fn).arg(mm->cm.en);
		}
	} catch (...) {
		for (MeshModel *mm : added)
			fscompat::deleteLayer(md, mm);
		if (before >= 0)
			md.setCurrentMesh(before);
		throw;
	}
	std::vector<int> ids;
	for (MeshModel *mm : added)
		ids.push_back(mm->id());
	if (!ids.empty())
		md.setCurrentMesh(ids.front());
	return ids;
}

/** One log line per measure; a measure that does not apply (null) is left out. */
void logMeasures(const QJsonObject &measures, QStringList &log)
{
	for (auto it = measures.begin(); it != measures.end(); ++it) {
		const QJsonValue v = it.value();
		if (v.isNull() || v.isUndefined())
			continue;
		const QString text = v.isDouble() ? QString::number(v.toDouble(), 'g', 10)
		                     : v.isString() ? v.toString()
		                     : v.isBool() ? QString(v.toBool() ? "true" : "false")
		                     : QString::fromUtf8((v.isArray() ? QJsonDocument(v.toArray()) : QJsonDocument(v.toObject()))
		                                             .toJson(QJsonDocument::Compact));
		log << QString("fairspline: %1 = %2").arg(it.key(), text);
	}
}

/** Runs filter f on the current layer: checks, engine, layers. Returns the ids of the added layers. */
std::vector<int> runFilter(const cat::Filter *f, const QString &actionText, MeshDocument &md,
                           const RichParameterList &par, vcg::CallBackPos *cb, BridgeResult &r)
{
	QJsonObject params;
	std::vector<int> ids;
	if (!f)
		r.fail(Failure::Internal, "unknown filter " + actionText);
	else if (md.mm() == nullptr)
		r.fail(Failure::BadInput, "there is no current mesh layer; open or select one first");
	else if (!parametersToJson(*f, par, params, r.error))
		r.kind = Failure::BadInput;
	else
		fairspline::runEngine(f->name, f->menuName, params, *md.mm(), cb, r);
	if (r.kind == Failure::None) {
		try {
			ids = addLayers(md, r);
		} catch (const std::exception &e) {
			r.fail(Failure::Internal, QString("cannot add the result layers: %1").arg(e.what()));
		}
	}
	QJsonObject last;
	last["ok"] = r.kind == Failure::None;
	if (!r.engine.isEmpty())
		last["engine"] = r.engine;
	if (r.kind == Failure::None) {
		logMeasures(r.measures, r.log);
		QJsonArray idArray;
		for (int id : ids)
			idArray.append(id);
		last["measures"] = r.measures;
		last["layer_ids"] = idArray;
	} else {
		last["kind"] = fairspline::failureName(r.kind);
		last["error"] = r.error;
	}
	setLastReport(last);
	return ids;
}


}  // namespace

extern "C" const char *fairspline_last_report()
{
	std::lock_guard<std::mutex> lock(lastReportMutex);
	return lastReport.c_str();
}


FilterFairsplinePlugin::FilterFairsplinePlugin()
{
	for (int i = 0; i < cat::nFilters; ++i)
		typeList.push_back(i);
	for (auto tt : types())
		actionList.push_back(new QAction(filterName(tt), this));
}

QString FilterFairsplinePlugin::pluginName() const { return "FilterFairspline"; }

QString FilterFairsplinePlugin::filterName(fscompat::FilterId id) const
{
	const cat::Filter *f = catalogueFilter(id);
	return f ? QString::fromUtf8(f->menuName) : QString();
}

QString FilterFairsplinePlugin::filterInfo(fscompat::FilterId id) const
{
	const cat::Filter *f = catalogueFilter(id);
	if (!f)
		return QString("Unknown filter");
	return QString::fromUtf8(fscompat::DIALOG_SCROLLS ? f->info : f->dialogInfo);
}

#if FAIRSPLINE_MESHLAB_API >= 2022  // the filter interface of MeshLab 2022.02 and later, pymeshlab

namespace {

/** The measures as filter output values, the types pymeshlab turns into Python: numbers, bools,
 *  number lists (Eigen vectors -> numpy arrays), nested objects flattened as parent_child. Strings
 *  and nulls have no pymeshlab type; they are in the log and in fairspline_last_report(). */
void toOutputValues(const QJsonObject &o, const std::string &prefix, std::map<std::string, QVariant> &out)
{
	for (auto it = o.begin(); it != o.end(); ++it) {
		const std::string key = prefix + it.key().toStdString();
		const QJsonValue v = it.value();
		if (v.isBool()) {
			out[key] = v.toBool();
		} else if (v.isDouble()) {
			const QVariant var = v.toVariant();
			const double d = v.toDouble();
			if ((var.type() == QVariant::LongLong || var.type() == QVariant::Int) && d >= INT_MIN && d <= INT_MAX)
				out[key] = int(d);
			else
				out[key] = d;
		} else if (v.isArray()) {
			const QJsonArray a = v.toArray();
			Eigen::VectorXd vec(a.size());
			bool numeric = true;
			for (int i = 0; i < a.size() && numeric; ++i) {
				numeric = a[i].isDouble();
				vec[i] = a[i].toDouble();
			}
			if (numeric)
				out[key] = QVariant::fromValue(vec);
		} else if (v.isObject()) {
			toOutputValues(v.toObject(), key + "_", out);
		}
	}
}

}  // namespace

extern "C" void fairspline_restore_std_streams()
{
	static __gnu_cxx::stdio_sync_filebuf<char> out(stdout), err(stderr);  // what std::cout/cerr start with
	std::cout.flush();
	std::cout.rdbuf(&out);
	std::cerr.rdbuf(&err);
	qInstallMessageHandler(nullptr);
}

QString FilterFairsplinePlugin::pythonFilterName(ActionIDType id) const
{
	const cat::Filter *f = catalogueFilter(id);
	return f ? QString::fromUtf8(f->name) : QString();
}

FilterPlugin::FilterClass FilterFairsplinePlugin::getClass(const QAction *a) const
{
	return FilterClass(filterClasses(catalogueFilter(ID(a))));
}

FilterPlugin::FilterArity FilterFairsplinePlugin::filterArity(const QAction *) const { return SINGLE_MESH; }
int FilterFairsplinePlugin::getPreConditions(const QAction *) const { return MeshModel::MM_NONE; }
int FilterFairsplinePlugin::postCondition(const QAction *) const { return MeshModel::MM_NONE; }

RichParameterList FilterFairsplinePlugin::initParameterList(const QAction *a, const MeshModel &m)
{
	RichParameterList par;
	if (const cat::Filter *f = catalogueFilter(ID(a)))
		addParameters(*f, par, m);
	return par;
}

std::map<std::string, QVariant> FilterFairsplinePlugin::applyFilter(
	const QAction *action, const RichParameterList &par, MeshDocument &md,
	unsigned int &postConditionMask, vcg::CallBackPos *cb)
{
	const cat::Filter *f = catalogueFilter(ID(action));
	BridgeResult r;
	const std::vector<int> ids = runFilter(f, action->text(), md, par, cb, r);
	for (const QString &line : r.log)
		log("%s", qUtf8Printable(line));
	if (r.kind != Failure::None) {
		log(GLLogStream::WARNING, "fairspline error: %s", qUtf8Printable(r.error));
		throw MLException("fairspline: " + r.error);
	}
	postConditionMask = MeshModel::MM_NONE;  // the input layer is untouched
	std::map<std::string, QVariant> out;
	toOutputValues(r.measures, "", out);
	Eigen::VectorXd idVec(ids.size());
	for (size_t i = 0; i < ids.size(); ++i)
		idVec[i] = ids[i];
	out["layer_ids"] = QVariant::fromValue(idVec);
	if (cb) cb(100, "fairspline: done");
	return out;
}

MESHLAB_PLUGIN_NAME_EXPORTER(FilterFairsplinePlugin)

#else  // MeshLab 2020.09

QString FilterFairsplinePlugin::filterScriptFunctionName(FilterIDType id)
{
	const cat::Filter *f = catalogueFilter(id);
	return f ? QString::fromUtf8(f->name) : QString();
}

MeshFilterInterface::FilterClass FilterFairsplinePlugin::getClass(QAction *a)
{
	return FilterClass(filterClasses(catalogueFilter(ID(a))));
}

MeshFilterInterface::FILTER_ARITY FilterFairsplinePlugin::filterArity(QAction *) const { return SINGLE_MESH; }
int FilterFairsplinePlugin::getPreConditions(QAction *) const { return MeshModel::MM_NONE; }
int FilterFairsplinePlugin::postCondition(QAction *) const { return MeshModel::MM_NONE; }

/** MeshLab 2020.09's filter dialog (a floating dock) has no advanced parameters and grows with its
 *  rows, past a 1280 x 800 screen.  Once it is shown (after initParameterSet returns), a dialog taller
 *  than the screen gets its parameter rows in a scroll area and is fitted to the screen, so its title
 *  bar and Default/Help/Close/Apply stay on it.  Nothing happens outside the GUI. */
void fitDialogToScreen(const QString &title)
{
	QApplication *app = qobject_cast<QApplication *>(QCoreApplication::instance());
	if (!app)
		return;
	QTimer::singleShot(0, app, [title]() {
		for (QWidget *w : QApplication::topLevelWidgets()) {
			auto *dock = qobject_cast<QDockWidget *>(w);
			if (!dock || !dock->isVisible() || dock->windowTitle() != title || !dock->screen())
				continue;
			const QRect avail = dock->screen()->availableGeometry();
			const int excess = dock->frameGeometry().height() - avail.height();
			QWidget *frame = nullptr;
			for (QWidget *c : dock->findChildren<QWidget *>())
				if (c->inherits("RichParameterListFrame")) {
					frame = c;
					break;
				}
			if (excess <= 0 || !frame || !frame->parentWidget() || !frame->parentWidget()->layout())
				return;
			auto *scroll = new QScrollArea(frame->parentWidget());
			scroll->setFrameShape(QFrame::NoFrame);
			scroll->setWidgetResizable(true);
			scroll->setHorizontalScrollBarPolicy(Qt::ScrollBarAlwaysOff);
			frame->parentWidget()->layout()->replaceWidget(frame, scroll);
			scroll->setWidget(frame);
			const int bar = scroll->verticalScrollBar()->sizeHint().width();
			dock->setMinimumHeight(0);
			dock->resize(dock->width() + bar, dock->height() - excess);
			dock->move(dock->x(), avail.top());
			return;
		}
	});
}

void FilterFairsplinePlugin::initParameterSet(QAction *a, MeshModel &m, RichParameterList &par)
{
	if (const cat::Filter *f = catalogueFilter(ID(a))) {
		addParameters(*f, par, m);
		fitDialogToScreen(QString::fromUtf8(f->menuName));
	}
}

bool FilterFairsplinePlugin::applyFilter(QAction *action, MeshDocument &md, const RichParameterList &par,
                                         vcg::CallBackPos *cb)
{
	const cat::Filter *f = catalogueFilter(ID(action));
	BridgeResult r;
	runFilter(f, action->text(), md, par, cb, r);
	for (const QString &line : r.log)
		Log("%s", qUtf8Printable(line));
	if (r.kind != Failure::None) {
		errorMessage = "fairspline: " + r.error;
		Log(GLLogStream::WARNING, "fairspline error: %s", qUtf8Printable(r.error));
		return false;
	}
	if (cb) cb(100, (std::string("fairspline: done") + fscompat::CB_END).c_str());
	return true;
}

MESHLAB_PLUGIN_NAME_EXPORTER(FilterFairsplinePlugin)

#endif
